"""GPD-style grasp detection (ten Pas et al., 2017; GarbageNet's grasp planner), Algorithm 1:

    1. voxelise and filter the cloud C
    2. draw samples from S (the object's mask points), and one more at the object's top above
       its centroid, facing up off the support (`top_centre_frame`)
    3. for each sample p: the local reference frame F(p) = [n, b, a] from the normals within
       radius r: n the mean surface normal (the largest eigenvector of Σ nᵢnᵢᵀ), a the axis of
       minor principal curvature (the smallest one), b = a × n; on a flat patch, where a is
       noise, also the frame turned to close across the object's narrowest in-plane extent
    4. hand search: for orientations θ about a (approach −n turned by θ) and finger placements
       y along the closing axis b, push the hand along its approach until it would collide
       (solved in closed form for all placements at once, `push_depths`), back off one step;
       keep it if the closing region holds points
       on an object wider than the stroke, for a sample on a wall (its normal near level), also
       the frame turned to come down over the wall and close across it (`wall_frames`); its
       hands are kept only where both pads meet faces square on (`pads_meet_faces`)
    5. keep hands whose approach is within Θ of the allowed direction (top-down ± 30° here)
    6. score each hand and rank; seen from one camera, hands with an open pad in the space
       hidden behind the object go after the rest (`hidden.py`)

Step 6 is GPD's learned classifier. Here a hand is described by geometric features of the points
in its closing region (`hand_features`), scored by a logistic model: the one fitted to simulated
grasp outcomes (`models/grasp_scorer.json`, see `scorer.py`) when it ships, else a hand-set prior.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from wastesort.sense.cloud import Plane, voxel_down

from .antipodal import outward_normals
from .candidate import (
    Grasp,
    GraspConstraints,
    GraspPlan,
    clean_cloud,
    deviation_deg,
    footprint,
    grasp_frame,
    hand_collides,
    no_grasp,
)
from .hand import HandGeometry
from .hidden import clear_first, hidden_behind, with_sides
from .scorer import FEATURES, load_weights, score


@dataclass(frozen=True)
class GpdSettings:
    samples: int = 40
    frame_radius_m: float = 0.015
    orientations: int = 9  # θ over [−90°, 90°] about the curvature axis
    # GPD's finger placements: the hand slid along its closing axis across most of its opening,
    # so that a sample on a rim or an edge also yields the hand centred on the whole object.
    offsets_m: tuple[float, ...] = (-0.03, -0.02, -0.01, 0.0, 0.01, 0.02, 0.03)
    step_m: float = 0.005
    max_push_m: float = 0.12


FLAT_RATIO = 0.015  # Σ nnᵀ's middle over largest eigenvalue below this: a flat patch (a box's
# face 0.004–0.012 with 1 mm depth noise; a lying can 0.02–0.07)


def local_frames(
    p: np.ndarray, n: np.ndarray, samples: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """(S, 3, 3): columns n, b, a of each sample's reference frame (step 3); and (S,): whether
    the patch is flat, where the curvature axis a is noise."""
    tree = cKDTree(p)
    nearest = tree.query(samples, 3)[1]
    M, mean = np.empty((len(samples), 3, 3)), np.empty((len(samples), 3))
    for k, idx in enumerate(tree.query_ball_point(samples, radius)):
        N = n[idx] if len(idx) >= 3 else n[nearest[k]]
        M[k], mean[k] = N.T @ N, N.mean(0)
    vals, vecs = np.linalg.eigh(M)
    side = np.sign(np.einsum("si,si->s", vecs[:, :, 2], mean))
    normal, axis = vecs[:, :, 2] * np.where(side == 0, 1.0, side)[:, None], vecs[:, :, 0]
    frames = np.stack([normal, np.cross(axis, normal), axis], -1)
    return frames, vals[:, 1] < FLAT_RATIO * vals[:, 2]


def across_object_frames(frames: np.ndarray, p: np.ndarray) -> np.ndarray:
    """For frames on flat patches: the frame turned about its normal so that the closing axis b
    runs along the object's narrowest extent in the patch's plane. On a flat face the curvature
    axis points anywhere, so the hand search closes across a box or a bag at a random heading,
    mostly too wide for the stroke; the object's own shape says which heading fits."""
    normal = frames[:, :, 0]
    P = np.eye(3) - normal[:, :, None] * normal[:, None, :]
    closing = np.linalg.eigh(P @ np.cov(p.T) @ P)[1][:, :, 1]  # [:, :, 0] is the normal
    return np.stack([normal, closing, np.cross(normal, closing)], -1)


def top_centre_frame(p: np.ndarray, support: Plane) -> tuple[np.ndarray, np.ndarray]:
    """A sample at the object's top above its centroid, its frame's normal the support's: the
    2D picker's grasp point. On a standing cup every surface frame is on a wall, its normal
    level, so every hand turned from it is level and outside Θ; this one straddles the cup."""
    c = p.mean(0)
    e1, e2, up = support.basis().T
    return c + up * float(((p - c) @ up).max()), np.stack([up, e1, e2], 1)  # b = a × n


def footprint_top_frame(p: np.ndarray, support: Plane) -> tuple[np.ndarray, np.ndarray]:
    """A sample at the object's top over the centre of its footprint rectangle on the support,
    its frame's normal the support's and its closing axis across the rectangle's narrow side.
    On a lying carton 70 mm across, a hand straddling it clears each side by 2.5 mm in the
    search's 75 mm: the top centre over the cloud's centroid, 2 mm off the middle, with the
    closing axis of the cloud's spread, 2° off the sides, left no hand there (seed 9309)."""
    centre, sides = footprint(p, support)
    e = support.basis()[:, :2]
    up = support.n
    closing = e @ sides[0][1]
    top = e @ centre + up * (support.d + float(support.height(p).max()))
    return top, np.stack([up, closing, np.cross(up, closing)], 1)


def wall_frames(frames: np.ndarray, up: np.ndarray) -> np.ndarray:
    """For frames on walls (their normal near level): the frame turned about the wall's level
    tangent until its normal is the support's `up`, its closing axis b the wall's own normal.
    Every hand turned from a wall's frame about its curvature axis stays level, outside Θ; from
    this one the hand comes down over the wall and closes across it: a cup's or a bucket's rim,
    a tray's side, a handle, the local grasps GPD finds on objects wider than the stroke."""
    level = frames[:, :, 0] - (frames[:, :, 0] @ up)[:, None] * up
    level /= np.linalg.norm(level, axis=1, keepdims=True)
    ups = np.broadcast_to(up, level.shape)
    return np.stack([ups, level, np.cross(ups, level)], -1)  # n × b = a, as local_frames'


CONTACT_BAND_M = 0.004  # the points this far from the closing region's ends meet the pads
CONTACT_CONE_DEG = 35.0  # friction cone (μ ≈ 0.5) and the normals' scatter on a real cloud


def pads_meet_faces(X: np.ndarray, p: np.ndarray, n: np.ndarray, hand: HandGeometry) -> np.ndarray:
    """(H,): whether, for each hand, the points where each pad first touches the object face
    that pad, their normals within CONTACT_CONE_DEG of the closing axis (either sign: a wall
    seen from one side shows a single face between the pads). A hand over the edge or the
    corner of something wider than the stroke closes on a face that slopes away from a pad, and
    the squeeze wedges the object out of the hand; a hand across a rim or a wall does not."""
    keep = np.zeros(len(X), bool)
    cos_cone = np.cos(np.radians(CONTACT_CONE_DEG))
    for k, X_WG in enumerate(X):
        q = (p - X_WG[:3, 3]) @ X_WG[:3, :3]
        inside = hand.between_open_pads(q)
        if inside.sum() < 3:
            continue
        x = q[inside, 0]
        across = np.abs(n[inside] @ X_WG[:3, 0])
        ends = (x > x.max() - CONTACT_BAND_M, x < x.min() + CONTACT_BAND_M)
        keep[k] = all(np.median(across[e]) > cos_cone for e in ends)
    return keep


# Hands down the ranking checked for a pad in hidden space, per grasp returned.
LOOK_PER_GRASP = 5
COM_SCALE_M = 0.03  # offsets of the object's centroid are measured in these units


def hand_features(
    p_G: np.ndarray,
    n_x: np.ndarray,
    starts: np.ndarray,
    shifts: np.ndarray,
    width: float,
    hand: HandGeometry,
    tilt: np.ndarray,
    p_GO: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Features of the object's points in the closing region of each open hand at each of its
    placements (H, placements, 9), and whether that region holds enough points (5) to describe.

    `p_G`: the object's points in the frame of their hand, hand after hand from `starts`, and
    `n_x` their normals along its closing axis; each placement is its hand moved by
    `shifts` (H, placements, 3) within its own frame; `tilt` (H,): the approach's deviation over
    the allowed one; `p_GO` (H, 3): the object's centroid in each hand's frame. A hand far from
    the centroid along the fingers holds the object's weight at a lever arm, and the pads' grip
    lets it turn out of them."""
    hand_of = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(p_G)]))
    q = p_G[:, None] - shifts[hand_of]  # (points, placements, 3)
    reach = hand.pad_reach(width)
    inside = (
        (np.abs(q[..., 0]) < width / 2)
        & (np.abs(q[..., 1]) < hand.finger_width / 2)
        & (q[..., 2] > reach - hand.finger_depth)
        & (q[..., 2] < reach)
    )
    k = np.add.reduceat(inside.astype(np.int64), starts)
    x_max = np.maximum.reduceat(np.where(inside, q[..., 0], -np.inf), starts)
    x_min = np.minimum.reduceat(np.where(inside, q[..., 0], np.inf), starts)
    z_min = np.minimum.reduceat(np.where(inside, q[..., 2], np.inf), starts)
    across = np.add.reduceat(inside * np.abs(n_x)[:, None], starts)
    p_GO = p_GO[:, None] - shifts
    with np.errstate(invalid="ignore"):  # placements with no points are dropped by the caller
        feats = np.stack(
            [
                np.log1p(k) / 5.0,
                (x_max - x_min) / width,
                1.0 - np.abs(x_max + x_min) / width,
                np.minimum((reach - z_min) / hand.finger_depth, 1.0),
                across / np.maximum(k, 1),
                np.broadcast_to(tilt[:, None], k.shape),
                np.minimum(np.abs(p_GO[..., 1]) / COM_SCALE_M, 3.0),
                np.minimum(np.abs(p_GO[..., 0]) / COM_SCALE_M, 3.0),
                np.ones(k.shape),
            ],
            -1,
        )
    return feats, k >= 5


def push_depths(
    p_G: np.ndarray,
    starts: np.ndarray,
    X_start: np.ndarray,
    offsets: np.ndarray,
    width: float,
    hand: HandGeometry,
    c: GraspConstraints,
) -> np.ndarray:
    """For each open hand at X_start (H, 4, 4) slid by each of `offsets` along its closing axis:
    how far it can move along its approach before a pad meets a point, a point meets the hand
    behind the pads, or the pads reach the support; −1 where a pad already overlaps a point
    (step 4's hand search, solved in closed form for all hands and finger placements at once
    instead of stepping). `p_G` holds the points near each hand (the object's and its
    neighbours'), in its frame, hand after hand from `starts`."""
    near = (np.abs(p_G[:, 1]) <= hand.finger_width / 2)[:, None]
    x = np.abs(p_G[:, 0, None] - offsets[None, :])  # (points, placements)
    z = p_G[:, 2, None]
    reach = hand.pad_reach(width)
    slab = near & (x >= width / 2) & (x <= width / 2 + hand.finger_thickness)
    ahead = np.where(slab, z - reach, np.inf)  # a pad's leading edge meets the point after this
    # A hand starts just above its sample, which may lie on a side under the object's top: a
    # point over a pad, along the finger up to the palm, is as much in the way as one on it
    # (with a lying carton's sides drawn down, a finger inside the carton under its top was
    # taken, seed 9309).
    overlap = np.logical_or.reduceat(
        (ahead < 0) & (ahead > -hand.finger_depth - hand.palm_room), starts
    )
    out = np.minimum.reduceat(np.where(ahead >= 0, ahead, np.inf), starts)
    inner = np.where(near & (x < width / 2), z - reach + hand.finger_depth + hand.palm_room, np.inf)
    out = np.minimum(out, np.minimum.reduceat(inner, starts))
    if c.support is not None:
        down = -(X_start[:, :3, 2] @ c.support.n)
        tip = X_start[:, :3, 3] + X_start[:, :3, 2] * reach
        edges = np.r_[
            offsets - width / 2 - hand.finger_thickness,
            offsets + width / 2 + hand.finger_thickness,
        ]
        corners = tip[:, None] + edges[None, :, None] * X_start[:, None, :3, 0]
        h = c.support.height(corners.reshape(-1, 3)).reshape(len(tip), 2, -1).min(axis=1)
        towards = down > 1e-6
        out[towards] = np.minimum(out[towards], (h[towards] - c.clearance_m) / down[towards, None])
    return np.where(overlap, -1.0, out)


def hand_orientations(
    frames: np.ndarray, c: GraspConstraints, s: GpdSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For the samples' frames F = [n, b, a] (S, 3, 3): −n and b turned by each θ about the
    curvature axis a (Rodrigues); those within Θ, as (sample index, approach, closing)."""
    normal, closing0, axis = frames[:, :, 0], frames[:, :, 1], frames[:, :, 2]
    theta = np.linspace(-np.pi / 2, np.pi / 2, s.orientations)[None, :, None]
    cos, sin = np.cos(theta), np.sin(theta)

    def turned(v):
        along = np.sum(axis * v, axis=1)[:, None, None]
        return (
            v[:, None] * cos + np.cross(axis, v)[:, None] * sin + axis[:, None] * along * (1 - cos)
        )

    approach, closing = -turned(normal), turned(closing0)  # (S, θ, 3)
    keep = deviation_deg(approach, c) <= c.max_deviation_deg
    return np.nonzero(keep)[0], approach[keep], closing[keep]


def hand_points(
    p_all: np.ndarray, X_start: np.ndarray, hand: HandGeometry
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points in the slab each hand's fingers sweep across their width, the only ones that
    bear on it: (hand index, point index, the point in that hand's frame), hand after hand. The
    slab is widened by a hair so that rounding here cannot drop a point the exact tests keep."""
    y_W = X_start[:, :3, 1]
    off_slab = np.abs(y_W @ p_all.T - np.sum(X_start[:, :3, 3] * y_W, 1)[:, None])  # (H, N)
    h, i = np.nonzero(off_slab <= hand.finger_width / 2 + 1e-9)
    p_G = np.einsum("kj,kji->ki", p_all[i] - X_start[h, :3, 3], X_start[h, :3, :3])
    return h, i, p_G


def candidate_hands(
    p: np.ndarray,
    n: np.ndarray,
    frames: np.ndarray,
    samples: np.ndarray,
    hand: HandGeometry,
    c: GraspConstraints,
    s: GpdSettings,
) -> tuple[np.ndarray, np.ndarray]:
    """Steps 4–5: collision-free hands with points in their closing region, as (X_WG, features)."""
    width = hand.max_stroke - 0.005
    offsets = np.asarray(s.offsets_m, float)
    which, approach, closing = hand_orientations(frames, c, s)
    # Each hand starts with the pads' leading edge just outside the surface, then pushes in.
    start = samples[which] - approach * (hand.pad_reach(width) + 0.01)
    X_start = grasp_frame(start, approach, closing)
    h, i, p_G = hand_points(c.with_obstacles(p), X_start, hand)  # the object's points first
    own = i < len(p)
    if not own.any():
        return np.empty((0, 4, 4)), np.empty((0, 9))
    near, starts = np.unique(h, return_index=True)
    d = np.minimum(push_depths(p_G, starts, X_start[near], offsets, width, hand, c), s.max_push_m)
    # Only hands with some of the object near them can hold it: the features read its points.
    mine, first = np.unique(h[own], return_index=True)
    d = d[np.searchsorted(near, mine)] - s.step_m
    n_x = np.einsum("kj,kj->k", n[i[own]], X_start[h[own], :3, 0])
    X_start = X_start[mine]
    # Every placement is its hand moved within its own frame: points are put in G once.
    shifts = np.stack(np.broadcast_arrays(offsets, 0.0, d), -1)  # (H, placements, 3)
    tilt = deviation_deg(X_start[:, :3, 2], c) / c.max_deviation_deg
    p_GO = np.einsum("hj,hji->hi", p.mean(0) - X_start[:, :3, 3], X_start[:, :3, :3])
    feats, held = hand_features(p_G[own], n_x, first, shifts, width, hand, tilt, p_GO)
    k, j = np.nonzero((d >= 0) & held)
    X = X_start[k].copy()
    X[:, :3, 3] += X[:, :3, 2] * d[k, j, None] + X[:, :3, 0] * offsets[j, None]
    return X, feats[k, j]


def features_at(
    X: np.ndarray, p: np.ndarray, n: np.ndarray, hand: HandGeometry, c: GraspConstraints
) -> np.ndarray:
    """The scorer's features (H, 9) of hands at the poses X (H, 4, 4) on the object's points
    `p` (normals `n`): what step 6 sees, for a grasp any planner chose. A hand with fewer than
    five points between its pads gets the features of an empty one."""
    width = hand.max_stroke - 0.005
    h, i, p_G = hand_points(p, X, hand)
    feats = np.zeros((len(X), len(FEATURES)))
    feats[:, -1] = 1.0
    if not len(h):
        return feats
    mine, starts = np.unique(h, return_index=True)
    n_x = np.einsum("kj,kj->k", n[i], X[h, :3, 0])
    tilt = deviation_deg(X[mine, :3, 2], c) / c.max_deviation_deg
    p_GO = np.einsum("hj,hji->hi", p.mean(0) - X[mine, :3, 3], X[mine, :3, :3])
    f, held = hand_features(p_G, n_x, starts, np.zeros((len(mine), 1, 3)), width, hand, tilt, p_GO)
    feats[mine[held[:, 0]]] = f[held[:, 0], 0]
    return feats


def rescored(
    grasps: list[Grasp],
    p_W: np.ndarray,
    hand: HandGeometry,
    c: GraspConstraints,
    weights: np.ndarray | None = None,
) -> list[Grasp]:
    """Any planner's grasps scored by step 6's model, best first: one probability of success
    for every grasp, comparable across objects and planners (a planner's own score is a rank:
    the 2D centre pick gives each object's first grasp 1.0)."""
    if not grasps:
        return []
    p = voxel_down(clean_cloud(p_W)[0], 0.004)
    n = outward_normals(p, None if c.support is None else c.support.n)
    feats = features_at(np.stack([g.X_WG for g in grasps]), p, n, hand, c)
    probs = score(feats, load_weights() if weights is None else weights)
    out = [replace(g, score=float(s), features=f) for g, s, f in zip(grasps, probs, feats)]
    return sorted(out, key=lambda g: -g.score)


def plan_gpd(
    p_W: np.ndarray,
    hand: HandGeometry,
    constraints: GraspConstraints = GraspConstraints(),
    sample_points: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    settings: GpdSettings = GpdSettings(),
    weights: np.ndarray | None = None,
) -> GraspPlan:
    """`weights` of the logistic scorer; by default the shipped scorer's, else the prior."""
    if weights is None:
        weights = load_weights()
    p_W, why = clean_cloud(p_W)
    if why:
        return no_grasp(why)
    drop = constraints.sides_drop and constraints.support is not None
    if drop:
        p_W = with_sides(p_W, constraints.support)
    # Wider than the open gap across every heading seen from above, the object can only be
    # held by a part of it: a rim, a wall, a handle.
    narrowest = (
        footprint(p_W, constraints.support)[1][0][0] if constraints.support is not None else 0.0
    )
    wide = narrowest > hand.max_stroke
    rng = rng or np.random.default_rng(0)
    p = voxel_down(p_W, 0.004)  # step 1
    if len(p) < 10:
        return no_grasp(f"too few points after down-sampling ({len(p)})")
    n = outward_normals(p, None if constraints.support is None else constraints.support.n)
    pool = voxel_down(np.asarray(sample_points, float), 0.004) if sample_points is not None else p
    pool = pool[np.isfinite(pool).all(1)] if len(pool) else p
    samples = pool[rng.choice(len(pool), min(settings.samples, len(pool)), replace=False)]
    frames, flat = local_frames(p, n, samples, settings.frame_radius_m)
    if flat.any():
        frames = np.concatenate([frames, across_object_frames(frames[flat], p)])
        samples = np.concatenate([samples, samples[flat]])
    if constraints.support is not None:
        up = constraints.support.n
        level = np.abs(frames[:, :, 0] @ up) < np.sin(np.radians(constraints.max_deviation_deg))
        wall = level & wide  # an object the hand spans is held across the whole of it
        top, F_top = top_centre_frame(p, constraints.support)
        frames = np.concatenate(
            [frames, wall_frames(frames[wall], up), across_object_frames(F_top[None], p)]
        )
        samples = np.concatenate([samples, samples[wall], top[None]])
        if drop:
            top, F_top = footprint_top_frame(p, constraints.support)
            frames, samples = np.concatenate([frames, F_top[None]]), np.vstack([samples, top])
    X, feats = candidate_hands(p, n, frames, samples, hand, constraints, settings)
    if wide and len(X):
        keep = pads_meet_faces(X, p, n, hand)
        if not keep.any():
            return no_grasp(
                f"object wider than the stroke ({narrowest:.3f} > {hand.max_stroke:.3f} m) "
                "with no rim, wall or handle the pads meet face on",
                len(X),
            )
        X, feats = X[keep], feats[keep]
    if not len(X):
        return no_grasp("no collision-free hand holds points in its closing region")
    probs = score(feats, weights)
    order = distinct(np.argsort(-probs), X)
    # Sides drawn down to the support leave no hidden space a pad could come down into unseen:
    # the seen top and the drawn sides bound the item, and beyond them lies the support.
    if constraints.viewpoint_W is not None and not drop:
        hidden = hidden_behind(p, constraints.viewpoint_W, constraints.support)
        keep = constraints.max_grasps
        order = clear_first(order, X, hidden, hand, keep, LOOK_PER_GRASP * keep)
    order = order[: constraints.max_grasps]
    if wide:
        X = X.copy()
        X[order] = [centred(X[i], p, hand, constraints) for i in order]
    grasps = [
        Grasp(X[i], _closing_width(X[i], p, hand), float(probs[i]), "gpd", feats[i]) for i in order
    ]
    return GraspPlan(grasps, None, len(X))


def distinct(order: np.ndarray, X: np.ndarray) -> np.ndarray:
    """`order` without the hands that repeat a better one's pose (to a millimetre and 0.01 of
    each axis): a sample drawn twice, or on a flat wall, gives the same hand more than once."""
    key = np.c_[np.round(X[order, :3, 3], 3), np.round(X[order, :3, :3].reshape(-1, 9), 2)]
    _, first = np.unique(key, axis=0, return_index=True)
    return order[np.sort(first)]


def centred(X_WG: np.ndarray, p: np.ndarray, hand: HandGeometry, c: GraspConstraints) -> np.ndarray:
    """The hand slid along its closing axis to the middle of the points between its pads, so
    that both pads meet a rim or a wall at once rather than one pushing it across the gap; the
    hand as it was where the slid one would collide."""
    q = (p - X_WG[:3, 3]) @ X_WG[:3, :3]
    inside = hand.between_open_pads(q)
    if not inside.any():
        return X_WG
    x = q[inside, 0]
    X = X_WG.copy()
    X[:3, 3] += X_WG[:3, 0] * (x.max() + x.min()) / 2
    return X_WG if hand_collides(X, float(np.ptp(x)), c.with_obstacles(p), hand, c) else X


def _closing_width(X_WG: np.ndarray, p: np.ndarray, hand: HandGeometry) -> float:
    """Extent of the points between the pads along the closing axis: what the pads will span."""
    p_G = (p - X_WG[:3, 3]) @ X_WG[:3, :3]
    inside = hand.in_pad_band(p_G) & (np.abs(p_G[:, 0]) < hand.max_stroke / 2)
    x = p_G[inside, 0]
    return float(x.max() - x.min()) if len(x) else 0.0
