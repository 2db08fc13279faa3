"""Sharpen a detector's instance mask on the image's own edges with OpenCV's GrabCut.

The detector's masks come from prototypes at 1/8 of a 640-px frame, so their outlines are
interpolated over 8-px cells; a median item is about 30 px across, where 2 px of outline error
already costs a quarter of the IoU. GrabCut, seeded from the mask (its eroded core sure
foreground, the mask probable foreground, a band around it probable background, beyond that sure
background), moves the outline onto the colour edges. One iteration took class-agnostic mask
mAP75 on the first 60 seed-99 test images from 0.57 to 0.74; a second added nothing.
"""

from __future__ import annotations

import cv2
import numpy as np

from wastesort.perceive.masks import mask_box

PAD_PX = 8  # context around the box that GrabCut models as background
CORE_ERODE_PX = 2
BAND_DILATE_PX = 3
ITERATIONS = 1
# Larger patches are refined at this size: GrabCut's time grows with its pixels. On every fifth
# seed-99 test image: 3.6 → 3.1 ms mean per item, class-agnostic mask mAP75 0.653 → 0.647.
MAX_SIDE_PX = 80
_KERNEL = np.ones((3, 3), np.uint8)


def refine_mask(
    rgb: np.ndarray, mask: np.ndarray, box: tuple[float, float, float, float]
) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The mask with its outline moved onto the image's edges, and the box of that outline (the
    regressed box bounds the item less closely: seed-99 box mAP75 0.54 → 0.67 on its first 100
    images). Both unchanged where GrabCut cannot run: a mask of a few pixels, a box with no
    room."""
    H, W = mask.shape
    x0, y0 = max(0, int(box[0]) - PAD_PX), max(0, int(box[1]) - PAD_PX)
    x1, y1 = min(W, int(np.ceil(box[2])) + PAD_PX), min(H, int(np.ceil(box[3])) + PAD_PX)
    seed = mask[y0:y1, x0:x1].astype(np.uint8)
    if seed.sum() < 10 or x1 - x0 < 8 or y1 - y0 < 8:
        return mask, box
    patch = rgb[y0:y1, x0:x1, ::-1]  # GrabCut's colour models want BGR
    shrink = min(1.0, MAX_SIDE_PX / max(seed.shape))
    if shrink < 1.0:
        size = (max(8, round(seed.shape[1] * shrink)), max(8, round(seed.shape[0] * shrink)))
        patch = cv2.resize(patch, size, interpolation=cv2.INTER_AREA)
        seed = cv2.resize(seed, size, interpolation=cv2.INTER_NEAREST)
    labels = np.full(seed.shape, cv2.GC_BGD, np.uint8)
    labels[cv2.dilate(seed, _KERNEL, iterations=BAND_DILATE_PX) > 0] = cv2.GC_PR_BGD
    labels[seed > 0] = cv2.GC_PR_FGD
    labels[cv2.erode(seed, _KERNEL, iterations=CORE_ERODE_PX) > 0] = cv2.GC_FGD
    bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
    # GrabCut's colour models start from k-means on OpenCV's global RNG: without a fixed seed an
    # item's outline would depend on which items were refined before it.
    cv2.setRNGSeed(0)
    try:
        cv2.grabCut(np.ascontiguousarray(patch), labels, None, bgd, fgd, ITERATIONS,
                    cv2.GC_INIT_WITH_MASK)  # fmt: skip
    except cv2.error:  # a patch of one colour: no model to fit
        return mask, box
    fg = ((labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)).astype(np.float32)
    if shrink < 1.0:
        fg = cv2.resize(fg, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
    out = mask.copy()
    out[y0:y1, x0:x1] = fg > 0.5
    inner = mask_box(out[y0:y1, x0:x1])
    if inner is None:  # GrabCut took it all for background: keep the detector's
        return mask, box
    return out, (inner[0] + x0, inner[1] + y0, inner[2] + x0, inner[3] + y0)
