"""The space one camera cannot see: behind an object's seen surface, along the camera's rays.

From one viewpoint an object's cloud is its near side only, and what lies behind it may be more
of the object: a paper ball's lower half, a carton's far wall, the side of a can turned away. An
open pad in such space may come down on the object, or close above its widest part, on a slope
that squeezes it out as the hand lifts. GPD's grasp images carry the unobserved space as
channels of their own (ten Pas et al., 2017) for this.
"""

from __future__ import annotations

import numpy as np

from wastesort.sense.cloud import Plane

from .hand import HandGeometry

HIDDEN_DEPTH_M = 0.08  # how far behind its seen surface an object may go on (items: 5–30 cm)
HIDDEN_STEP_M = 0.005


def hidden_behind(p_W: np.ndarray, p_W_eye: np.ndarray, support: Plane | None = None) -> np.ndarray:
    """Points of the space behind the cloud `p_W` seen from `p_W_eye`, out to HIDDEN_DEPTH_M
    along each ray, and above the support (nothing hides under it)."""
    u = p_W - np.asarray(p_W_eye, float)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    t = np.arange(HIDDEN_STEP_M, HIDDEN_DEPTH_M + 1e-9, HIDDEN_STEP_M)
    h = (p_W[None] + t[:, None, None] * u[None]).reshape(-1, 3)
    return h if support is None else h[support.height(h) > 0.002]


FOOTPRINT_CELL_M = 0.004  # GPD's voxel


def _footprint_cells(p_W: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plan-view cells (FOOTPRINT_CELL_M, in the support's basis B) the points fall in: a
    grid with a free cell round them, and each point's cell in it."""
    uv = np.floor(p_W @ B / FOOTPRINT_CELL_M)
    ij = (uv - uv.min(0) + 1).astype(int)
    grid = np.zeros(ij.max(0) + 2, bool)
    grid[tuple(ij.T)] = True
    return grid, ij


def with_sides(p_W: np.ndarray, support: Plane) -> np.ndarray:
    """The cloud of an item lying on the support, seen from above by one camera, with its sides
    drawn straight down from its outline to the support: each point in an outline cell of the
    plan view (FOOTPRINT_CELL_M) repeated every FOOTPRINT_CELL_M under it. The camera sees a
    carton's or a box's top, and their sides not at all where they face away: a top grasp
    straddling the item then has nothing in its closing region, and every hand left closes over
    the top and shuts on nothing (seed 9309: a lying carton 70 mm across, in an 80 mm stroke)."""
    grid, ij = _footprint_cells(p_W, support.basis()[:, :2])
    inner = grid.copy()
    inner[1:-1, 1:-1] &= grid[:-2, 1:-1] & grid[2:, 1:-1] & grid[1:-1, :-2] & grid[1:-1, 2:]
    edge = p_W[(grid & ~inner)[tuple(ij.T)]]
    h = support.height(edge)
    steps = np.arange(FOOTPRINT_CELL_M, max(float(h.max(initial=0.0)), 0.0), FOOTPRINT_CELL_M)
    down = edge[:, None] - steps[None, :, None] * support.n  # (points, steps, 3)
    below = (h[:, None] - steps[None]) > FOOTPRINT_CELL_M / 2
    return np.vstack([p_W, down[below]])


def pad_in_hidden(X_WG: np.ndarray, hidden_W: np.ndarray, hand: HandGeometry) -> bool:
    """Whether an open pad of the hand at X_WG lies in hidden space."""
    q = (hidden_W - X_WG[:3, 3]) @ X_WG[:3, :3]
    x = np.abs(q[:, 0])
    pad = (x > hand.max_stroke / 2) & (x < hand.max_stroke / 2 + hand.finger_thickness)
    return bool(np.any(pad & hand.in_pad_band(q) & (q[:, 2] < hand.reach_open)))


def clear_first(
    order: np.ndarray,
    X_WG: np.ndarray,
    hidden_W: np.ndarray,
    hand: HandGeometry,
    keep: int,
    look: int,
) -> list[int]:
    """The best `keep` of the ranking `order` (indices into `X_WG`), hands with a pad in hidden
    space after the rest; only the first `look` are checked, to bound the cost."""
    clear, blind = [], []
    for i in order[:look]:
        (blind if pad_in_hidden(X_WG[i], hidden_W, hand) else clear).append(int(i))
        if len(clear) == keep:
            break
    return (clear + blind)[:keep]
