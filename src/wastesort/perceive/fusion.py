"""Multi-view fusion with spatial voting (DrakeSort, Sec. III-B).

Each camera gives per-object observations: a world-frame cloud and a label. Observations from
different views belong to one object when their clouds overlap in space (single-linkage over 3D
proximity, at most one observation per view in an object, so two items side by side are not
merged through a third). Each observation then votes its material with its
confidence as weight; the heaviest material wins. A vote split whose runner-up weighs at least
`tie_ratio` of the winner is a tie, and any dissent is recorded, so a caller can see how sure
the fused label is rather than only what it is.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from wastesort.sense.cloud import Plane, voxel_down
from wastesort.world.taxonomy import MATERIAL_BIN, Bin, Material

from .labels import MaterialLabel


@dataclass(frozen=True)
class Observation:
    """One object as one camera saw it."""

    camera: str
    p_W: np.ndarray = field(repr=False)  # (N, 3) its cleaned cloud
    label: MaterialLabel
    mask: np.ndarray | None = field(default=None, repr=False)  # (H, W) bool in that camera
    occluded: float = 0.0  # share of the mask's outline hidden by nearer things (`occlusion`)

    @property
    def centroid_W(self) -> np.ndarray:
        return self.p_W.mean(0)


@dataclass(frozen=True)
class FusedObject:
    p_W: np.ndarray = field(repr=False)  # (N, 3) merged cloud, voxel-down-sampled
    p_WO: np.ndarray  # estimated centre of the object O (see `object_center`)
    material: Material
    bin: Bin
    confidence: float  # winner's share of the vote weight
    votes: dict[str, float]  # material → summed weight
    views: tuple[Observation, ...] = field(repr=False)
    tie: bool = False
    disagreement: bool = False  # some view voted for another material

    @property
    def occluded(self) -> float:
        """The least hidden view's share: one view that sees the whole object is enough."""
        return min((o.occluded for o in self.views), default=0.0)

    @property
    def kind(self) -> str | None:
        """The kind most views of the winning material named, if any named one."""
        kinds = [o.label.kind for o in self.views if o.label.material == self.material]
        kinds = [k for k in kinds if k]
        return max(set(kinds), key=kinds.count) if kinds else None


def overlap(a: np.ndarray, b: np.ndarray, touch: float) -> float:
    """Share of the smaller cloud's points within `touch` of the other cloud. Two views of one
    object overlap where they see the same surface; two objects side by side only touch."""
    small, large = (a, b) if len(a) <= len(b) else (b, a)
    d, _ = cKDTree(large).query(small, distance_upper_bound=touch)
    return float(np.isfinite(d).mean())


def associate(
    observations: list[Observation], radius: float, touch: float = 0.006, share: float = 0.3
) -> list[list[int]]:
    """Groups of observation indices, one group per physical object.

    Greedy single-linkage: pairs are joined most-overlapping first while their clouds overlap
    by at least `share` (or, for clouds too sparse to overlap, their centroids lie within
    `radius`), and the merge keeps at most one observation per camera.
    """
    n = len(observations)
    c = np.array([o.centroid_W for o in observations]).reshape(n, 3)
    d = np.linalg.norm(c[:, None] - c[None], axis=2)
    clouds = [voxel_down(o.p_W, touch / 2) for o in observations]
    pairs = []
    for i in range(n):
        for j in range(i + 1, n):
            if observations[i].camera == observations[j].camera or d[i, j] > 0.3:
                continue
            o = overlap(clouds[i], clouds[j], touch)
            if o >= share or d[i, j] < radius:
                pairs.append((-o, d[i, j], i, j))
    group = list(range(n))
    members = {i: {i} for i in range(n)}
    for *_, i, j in sorted(pairs):
        gi, gj = group[i], group[j]
        if gi == gj:
            continue
        cams_i = {observations[k].camera for k in members[gi]}
        cams_j = {observations[k].camera for k in members[gj]}
        if cams_i & cams_j:
            continue
        for k in members[gj]:
            group[k] = gi
        members[gi] |= members.pop(gj)
    return [sorted(m) for m in members.values()]


def vote(views: list[Observation], tie_ratio: float = 0.999) -> tuple[Material, dict, bool, bool]:
    weight: dict[Material, float] = defaultdict(float)
    for o in views:
        weight[o.label.material] += max(o.label.confidence, 1e-6)
    ranked = sorted(weight.items(), key=lambda kv: (-kv[1], kv[0].value))
    winner = ranked[0][0]
    tie = len(ranked) > 1 and ranked[1][1] >= tie_ratio * ranked[0][1]
    return winner, {m.value: round(w, 4) for m, w in ranked}, tie, len(ranked) > 1


def fuse(
    observations: list[Observation],
    support: Plane | None = None,
    radius: float = 0.05,
    voxel: float = 0.003,
) -> list[FusedObject]:
    """Objects from all views' observations, their clouds merged and labels voted."""
    out = []
    for idx in associate(observations, radius) if observations else []:
        views = [observations[i] for i in idx]
        material, votes, tie, dissent = vote(views)
        p_W = voxel_down(np.vstack([o.p_W for o in views]), voxel)
        out.append(
            FusedObject(
                p_W,
                object_center(p_W, support),
                material,
                MATERIAL_BIN[material],
                votes[material.value] / sum(votes.values()),
                votes,
                tuple(views),
                tie,
                dissent,
            )
        )
    return out


def object_center(p_W: np.ndarray, support: Plane | None, resting_gap: float = 0.02) -> np.ndarray:
    """Estimated centre of an object from the part of it the cameras see.

    Cameras see only an object's upper, outer surface, so the mean of its points sits high and
    toward the cameras. An object that rests on the support (its lowest seen point within
    `resting_gap` of it) has its centre half-way between the support and its top, and mid-way
    across its extent along the support. Otherwise (stacked, or the support is a plane further
    down) the middle of the seen extent is the best guess. Extents are min to max: outliers were
    removed per view, and percentiles would pull the sparsely seen far side inward.
    """
    if support is None:
        return (p_W.min(0) + p_W.max(0)) / 2
    B = support.basis()
    q = p_W @ B
    lo, hi = q.min(0), q.max(0)
    bottom = support.d if lo[2] - support.d < resting_gap else lo[2]
    return B @ np.r_[(lo[:2] + hi[:2]) / 2, (hi[2] + bottom) / 2]
