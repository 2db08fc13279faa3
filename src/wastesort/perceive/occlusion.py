"""How much of an object a view may be missing: the share of its mask's outline where something
nearer to the camera borders it (another item lying over it, the arm passing above) or where
the image ends. Such a view's centre and extent are those of the visible part only, so a grasp
planned on it lands off the object.

The test is on depth alone, so it holds for a real camera as for ours: an outline pixel is
hidden when a pixel just outside the mask, within `reach_px`, is nearer by more than
`margin_m`. The object's own pixels are left out of that comparison (a cylinder's flank falls
away steeply from its top at the silhouette).
"""

from __future__ import annotations

import cv2
import numpy as np

from wastesort.sense.cloud import mask_window

# More than this share of the outline hidden, and a view's centre and extent are not the object's:
# on the conveyor, 8 of 9 grasps on such items missed against 15 of 103 on the rest (four 2-minute
# episodes, seeds 7000-7003).
MAX_OCCLUDED = 0.25


def occluded_fraction(
    depth: np.ndarray, mask: np.ndarray, reach_px: int = 3, margin_m: float = 0.02
) -> float:
    """Share (0–1) of the mask's outline that borders a nearer surface or the image edge."""
    if not mask.any():
        return 1.0
    # Only the mask's box and a margin matter: crop, and remember where the image ends.
    h, wd = mask.shape
    rs, cs = mask_window(mask, reach_px + 1)
    r0, r1, c0, c1 = rs.start, rs.stop, cs.start, cs.stop
    at_edge = np.zeros((r1 - r0, c1 - c0), bool)
    at_edge[: max(reach_px - r0, 0), :] = True
    at_edge[max(h - reach_px - r0, 0) :, :] = True
    at_edge[:, : max(reach_px - c0, 0)] = True
    at_edge[:, max(wd - reach_px - c0, 0) :] = True
    mask, depth = mask[r0:r1, c0:c1], depth[r0:r1, c0:c1]
    m = mask.astype(np.uint8)
    k = np.ones((3, 3), np.uint8)
    outline = m.astype(bool) & ~cv2.erode(m, k, borderValue=0).astype(bool)
    # Outside the mask; invalid depth (no return) hides nothing.
    others = np.where(mask | ~np.isfinite(depth) | (depth <= 0), np.inf, depth).astype(np.float32)
    w = 2 * reach_px + 1
    nearest = cv2.erode(others, np.ones((w, w), np.uint8), borderType=cv2.BORDER_REPLICATE)
    hidden = outline & ((nearest < depth - margin_m) | at_edge)
    return float(hidden.sum() / max(outline.sum(), 1))
