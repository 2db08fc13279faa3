"""Item patches for training a kind classifier, cut from `wastesort dataset` folders.

Written as Ultralytics' classification layout, `out/{train,val}/<kind>/*.png`. The boxes and
masks are the ground truth's, jittered the way a detector's are off (shift, scale, a mask a few
pixels too big or small), so the classifier learns from patches like those it will be given.
"""

from __future__ import annotations

import contextlib
import io
import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import imageio.v3 as iio
import numpy as np

from wastesort.errors import ConfigError, WastesortError
from wastesort.perceive.kind_crops import item_crop
from wastesort.world.taxonomy import KINDS

BOX_SHIFT = 0.08  # σ, of the box's longer side
BOX_SCALE = 0.10  # σ of the log of the size factor
MASK_PX = 2  # the mask grows or shrinks by up to this many pixels


@dataclass(frozen=True)
class CropSpec:
    sets: tuple[Path, ...]
    out: Path
    size: int = 64
    jitters: int = 3  # patches per training item; validation items get one
    seed: int = 0

    def validate(self) -> None:
        if self.size < 16:
            raise ConfigError("size", f"must be >= 16 px, got {self.size}")
        if self.jitters < 1:
            raise ConfigError("jitters", f"must be >= 1, got {self.jitters}")
        for d in self.sets:
            for split in ("train", "val"):
                if not (d / f"coco_{split}.json").is_file():
                    raise WastesortError(
                        f"{d / f'coco_{split}.json'}: not found; make the set with "
                        "`wastesort dataset`"
                    )


def jittered_box(box, rng: np.random.Generator) -> tuple[float, float, float, float]:
    """A COCO box (x, y, w, h) shifted and scaled as a detector's is off, as x0, y0, x1, y1."""
    x, y, w, h = box
    side = max(w, h)
    cx, cy = (
        x + w / 2 + rng.normal(0, BOX_SHIFT) * side,
        y + h / 2 + rng.normal(0, BOX_SHIFT) * side,
    )
    f = np.exp(rng.normal(0, BOX_SCALE))
    w, h = w * f, h * f
    return cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2


def jittered(box, mask: np.ndarray, rng: np.random.Generator):
    box = jittered_box(box, rng)
    k = int(rng.integers(-MASK_PX, MASK_PX + 1))
    if k:
        op = cv2.dilate if k > 0 else cv2.erode
        mask = op(mask, np.ones((2 * abs(k) + 1,) * 2, np.uint8))
    return box, mask


def export(spec: CropSpec, progress=None) -> int:
    """Writes the patches; returns how many. Patches already there are kept, not redone."""
    from pycocotools.coco import COCO

    spec.validate()
    written = 0
    for d in spec.sets:
        for split in ("train", "val"):
            with contextlib.redirect_stdout(io.StringIO()):
                coco = COCO(str(d / f"coco_{split}.json"))
            for kind in KINDS:
                (spec.out / split / kind).mkdir(parents=True, exist_ok=True)
            n_jit = spec.jitters if split == "train" else 1
            for img in coco.loadImgs(coco.getImgIds()):
                stem = f"{d.name}_{Path(img['file_name']).stem}"
                anns = coco.loadAnns(coco.getAnnIds(imgIds=img["id"]))
                names = [
                    spec.out / split / KINDS[a["category_id"] - 1] / f"{stem}_{a['id']}_{j}.png"
                    for a in anns
                    for j in range(n_jit)
                ]
                if all(p.exists() for p in names):
                    if progress:
                        progress()
                    continue
                rgb = iio.imread(d / img["file_name"])[..., :3]
                # Seeded per image, so a resumed export cuts the same patches.
                rng = np.random.default_rng([spec.seed, zlib.crc32(stem.encode())])
                it = iter(names)
                for a in anns:
                    gt_mask = coco.annToMask(a)
                    for _ in range(n_jit):
                        box, mask = jittered(a["bbox"], gt_mask, rng)
                        iio.imwrite(next(it), item_crop(rgb, box, mask, spec.size))
                        written += 1
                if progress:
                    progress()
    return written


def image_count(sets: tuple[Path, ...]) -> int:
    import json

    return sum(
        len(json.loads((d / f"coco_{s}.json").read_text())["images"])
        for d in sets
        for s in ("train", "val")
    )
