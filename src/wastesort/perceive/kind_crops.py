"""The square image patch a kind classifier reads for one detected item.

The detector runs at 320 px, where a median item is about 15 px across; the patch is cut from the
full-resolution image instead, so the classifier sees the item at twice that. Pixels outside the
item's (dilated) mask are faded toward grey rather than cut: in a heap the box holds neighbours
too, and the fade says which item is meant while keeping the context a wrong mask would hide.
"""

from __future__ import annotations

import cv2
import numpy as np

PAD_GREY = 114
MARGIN = 0.15  # of the box's longer side, on every side
FADE = 0.5  # how far pixels off the mask go toward grey
DILATE_PX = 3


def item_crop(
    rgb: np.ndarray, box: tuple[float, float, float, float], mask: np.ndarray | None, size: int
) -> np.ndarray:
    """(size, size, 3) uint8: the box squared about its centre, grown by MARGIN, padded with grey
    where it leaves the image, and resized."""
    x0, y0, x1, y1 = box
    side = max(x1 - x0, y1 - y0, 2.0) * (1 + 2 * MARGIN)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    # An affine warp does crop, pad and resize in one step, at sub-pixel placement.
    s = size / side
    A = np.array([[s, 0, size / 2 - s * cx], [0, s, size / 2 - s * cy]], np.float32)
    border = (PAD_GREY,) * 3
    patch = cv2.warpAffine(
        rgb,
        A,
        (size, size),
        flags=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=border,
    )
    if mask is None:
        return patch
    m = cv2.warpAffine(mask.astype(np.uint8), A, (size, size), flags=cv2.INTER_NEAREST)
    k = max(1, round(DILATE_PX * s))
    m = cv2.dilate(m, np.ones((2 * k + 1, 2 * k + 1), np.uint8)).astype(bool)
    faded = patch.astype(np.float32) * (1 - FADE) + PAD_GREY * FADE
    return np.where(m[..., None], patch, faded.astype(np.uint8))
