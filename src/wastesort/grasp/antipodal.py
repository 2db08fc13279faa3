"""Antipodal grasp sampling (DrakeSort).

Sample surface points; from each, cast a ray along −n through the object and take the farthest
point near the ray whose normal opposes n within the friction cone: the pair is antipodal.
Keep pairs whose width fits the stroke; the approach is the constraint direction (−z) made
perpendicular to the closing line, so the hand comes as nearly top-down as the pair allows.
Reject hands that sweep into the cloud or reach the support; rank by antipodality, then by how
close to vertical the approach is and how near the object's centre the grasp lies.
"""

from __future__ import annotations

import numpy as np

from wastesort.sense.cloud import normals, voxel_down

from .candidate import (
    Grasp,
    GraspConstraints,
    GraspPlan,
    back_off_palm,
    clean_cloud,
    deviation_deg,
    grasp_frame,
    hand_collides,
    no_grasp,
)
from .hand import HandGeometry


def outward_normals(p_W: np.ndarray, up_W: np.ndarray | None = None) -> np.ndarray:
    """Normals turned away from the cloud's centre: a fused cloud has no single eye to face.
    With `up_W` (the support's normal), those that then face more than 60° down are turned up:
    the cameras all look down on the support, so no face they see faces it. Seen into a cup or
    onto a can's lid, the centre lies above or level with the surface, and away from it is
    down."""
    c = p_W.mean(0)
    n = -normals(p_W, c)  # faces the centre, so the opposite faces out
    if up_W is not None:
        n[n @ np.asarray(up_W, float) < -0.5] *= -1
    return n


def plan_antipodal(
    p_W: np.ndarray,
    hand: HandGeometry,
    constraints: GraspConstraints = GraspConstraints(),
    sample_points: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    samples: int = 150,
    friction_deg: float = 25.0,
    ray_radius_m: float = 0.006,
) -> GraspPlan:
    p_W, why = clean_cloud(p_W)
    if why:
        return no_grasp(why)
    rng = rng or np.random.default_rng(0)
    p = voxel_down(p_W, 0.003)
    if len(p) < 10:
        return no_grasp(f"too few points after down-sampling ({len(p)})")
    n = outward_normals(p)
    pool = voxel_down(sample_points, 0.003) if sample_points is not None else p
    starts = pool[rng.choice(len(pool), min(samples, len(pool)), replace=False)]
    i_start = np.argmin(np.linalg.norm(starts[:, None] - p[None], axis=2), axis=1)
    cos_fc = np.cos(np.radians(friction_deg))
    a0 = np.asarray(constraints.approach_W, float)
    a0 /= np.linalg.norm(a0)
    centre = p.mean(0)

    grasps, considered = [], 0
    for i in i_start:
        d = -n[i]  # into the object
        rel = p - p[i]
        t = rel @ d
        off = np.linalg.norm(rel - t[:, None] * d, axis=1)
        ok = (off < ray_radius_m) & (t > hand.min_gap + 0.005) & (t < hand.max_stroke - 0.005)
        ok &= n @ d > cos_fc  # the far side's normal points on along the ray: it opposes n_i
        if not ok.any():
            continue
        j = np.flatnonzero(ok)[np.argmax(t[ok])]
        closing = (p[j] - p[i]) / t[j]
        a = a0 - (a0 @ closing) * closing
        if np.linalg.norm(a) < 1e-6:
            continue
        a /= np.linalg.norm(a)
        considered += 1
        if deviation_deg(a, constraints) > constraints.max_deviation_deg:
            continue
        X = grasp_frame((p[i] + p[j]) / 2, a, closing)
        X = back_off_palm(X, float(t[j]), p, hand)
        if X is None:
            continue
        X = _above_support(X, hand.pad_reach(float(t[j])), constraints)
        if hand_collides(X, float(t[j]), p, hand, constraints):
            continue
        antipodality = float(min(-n[i] @ closing, n[j] @ closing))
        upright = float(a @ a0)
        central = float(np.linalg.norm((X[:3, 3] - centre) - ((X[:3, 3] - centre) @ a) * a))
        score = antipodality + 0.5 * upright - 2.0 * central
        grasps.append(Grasp(X, float(t[j]), score, "antipodal"))
    if not grasps:
        reason = "no antipodal pair fits the hand" if not considered else "every hand collides"
        return no_grasp(reason, considered)
    grasps.sort(key=lambda g: -g.score)
    return GraspPlan(grasps[: constraints.max_grasps], None, considered)


def _above_support(X: np.ndarray, reach: float, c: GraspConstraints) -> np.ndarray:
    """Back the hand off along its approach until the pads' leading edge clears the support."""
    if c.support is None:
        return X
    tip = X[:3, 3] + X[:3, 2] * reach
    h = float(c.support.height(tip[None])[0])
    need = c.clearance_m + 0.001 - h
    if need <= 0:
        return X
    down = -(X[:3, 2] @ c.support.n)  # how much one metre of approach goes toward the support
    if down <= 1e-6:
        return X
    X = X.copy()
    X[:3, 3] -= X[:3, 2] * (need / down)
    return X
