"""A detection set from real photos of one item on a plain board (TrashNet's kind): each photo's
item outlined from how it differs from the board, written in `wastesort dataset`'s layout so
the two pool in `wastesort train`.

The outline is a pseudo-label, not a person's: pixels far in Lab from the board's colour (read
off the photo's border ring) seed GrabCut, whose largest region is the item. A photo where that
region covers under MIN_AREA or over MAX_AREA of the frame is left out and counted. Each item is
labelled with its material's stand-in kind (STAND_IN_KIND): a photo gives a material, not a kind,
and with a kind classifier the detector's classes only say that some item is there (`Detector`).

`photos.jsonl` has a row a photo: its source, and its file, material, split and box, or why it
was left out; the material classifier reads its patches from these rows, never from the kind.
"""

from __future__ import annotations

import json
import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import imageio.v3 as iio
import numpy as np

from wastesort.dataset.formats import (
    SPLITS,
    image_annotations,
    split_of,
    write_coco,
    write_data_yaml,
)
from wastesort.dataset.photos import Photo, read_photo
from wastesort.errors import WastesortError
from wastesort.tasks import Task, Where, run_tasks
from wastesort.text_files import read_text
from wastesort.world.taxonomy import Material

STAND_IN_KIND = {
    Material.GLASS: "glass_bottle",
    Material.METAL: "drink_can",
    Material.PLASTIC: "plastic_bottle",
    Material.PAPER: "crumpled_paper",
    Material.CARDBOARD: "cardboard_box",
    # What TrashNet calls trash is mostly wrappers, bags and straws.
    Material.OTHER: "plastic_bag",
}
MIN_AREA, MAX_AREA = 0.01, 0.9
BORDER = 0.04  # of the shorter side: the ring read as board
BOARD_MASK_VERSION = 1  # rows made by another outline are redone
WORK_PX = 320  # the outline is found at this longer side, then scaled up


@dataclass(frozen=True)
class PhotoSetResult:
    written: dict[str, int]  # per split
    left_out: dict[str, int]  # why → how many


def board_item_mask(rgb: np.ndarray) -> np.ndarray | None:
    """(H, W) bool mask of the one item on a plain board, or None where no single region of a
    plausible size stands out."""
    H, W = rgb.shape[:2]
    s = WORK_PX / max(H, W)
    size = (max(8, round(W * s)), max(8, round(H * s)))
    small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    h, w = small.shape[:2]
    lab = cv2.cvtColor(small, cv2.COLOR_RGB2LAB).astype(np.float32)
    b = max(2, round(BORDER * min(h, w)))
    ring = np.ones((h, w), bool)
    ring[b:-b, b:-b] = False
    # The board's light falls off and changes tint across a photo: its colour is a quadratic
    # surface fitted to the border ring, twice, the second time without the ring pixels the
    # first fit left far off (an item running off the frame).
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    u, v = xx / w - 0.5, yy / h - 0.5
    basis = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], -1)
    use = ring.copy()
    for _ in range(2):
        coef, *_ = np.linalg.lstsq(basis[use], lab[use], rcond=None)
        resid = lab - basis @ coef
        spread = np.maximum(np.median(np.abs(resid[use]), axis=0) * 1.4826, 2.0)
        dist = np.sqrt(((resid / spread) ** 2).sum(-1))
        use = ring & (dist < 4.0)
        if use.sum() < 50:
            return None
    # GrabCut as for a box round the item, the box being the frame less its border ring (the
    # item of a close-up runs off the frame); pixels of the board's colour start as board and
    # pixels far from it as item.
    gc = np.full((h, w), cv2.GC_PR_FGD, np.uint8)
    gc[dist < 2.5] = cv2.GC_PR_BGD
    gc[cv2.erode((dist > 8.0).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0] = cv2.GC_FGD
    gc[ring & (dist < 4.0)] = cv2.GC_BGD
    if (gc == cv2.GC_FGD).sum() + (gc == cv2.GC_PR_FGD).sum() < MIN_AREA * h * w:
        return None
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    try:
        bgr = cv2.cvtColor(small, cv2.COLOR_RGB2BGR)
        cv2.setRNGSeed(0)  # GrabCut's k-means starts from OpenCV's global RNG
        cv2.grabCut(bgr, gc, None, bgd, fgd, 3, cv2.GC_INIT_WITH_MASK)
    except cv2.error:
        return None
    fg = np.isin(gc, (cv2.GC_FGD, cv2.GC_PR_FGD)).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if n < 2:
        return None
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    item = (labels == largest).astype(np.uint8)
    # Holes (a label, a specular patch read as board) belong to the item.
    contours, _ = cv2.findContours(item, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(item, contours, -1, 1, thickness=cv2.FILLED)
    share = item.mean()
    if not MIN_AREA <= share <= MAX_AREA:
        return None
    return cv2.resize(item, (W, H), interpolation=cv2.INTER_LINEAR) > 0


def split_by_name(name: str) -> str:
    """80/10/10 by a hash of the file name, for a set that brings no split of its own."""
    return split_of(zlib.crc32(name.encode()))


def _photo_task(photo: Photo, split: str, out: Path) -> dict:
    """Outlines one photo's item and writes it into the set; the row says what became of it."""
    read = read_photo(photo.path)
    mask = board_item_mask(read.rgb) if read.rgb is not None else None
    if read.rgb is None:
        return {"left_out": f"unreadable: {read.problem}"}
    if mask is None:
        return {"left_out": "no single item found against the board"}
    name = f"{photo.material.value}_{photo.path.stem}"
    file_name = f"images/{split}/{name}.jpg"
    iio.imwrite(out / file_name, read.rgb, quality=95)
    record = image_annotations(np.where(mask, 0, -1), [STAND_IN_KIND[photo.material]], file_name)
    (out / "labels" / split / f"{name}.txt").write_text("\n".join(record["yolo"]) + "\n")
    # The annotation file is written last: its presence marks the photo as done.
    (out / "ann" / f"{name}.json").write_text(
        json.dumps({k: v for k, v in record.items() if k != "yolo"})
    )
    return {"file_name": file_name, "material": photo.material.value, "split": split,
            "box": record["annotations"][0]["bbox"]}  # fmt: skip


def write_photo_set(
    photos: list[Photo],
    out: Path,
    splits: dict[str, str] | None = None,
    where: Where = Where(),
    progress=None,
) -> PhotoSetResult:
    """Writes the set under `out`, one task a photo. `splits` maps a photo's file name to its
    split (a set's own official split; a photo it does not name is left out); without it,
    `split_by_name`. A rerun redoes only the photos not yet done."""
    for name, split in (splits or {}).items():
        if split not in SPLITS:
            raise WastesortError(f"splits: {name}: unknown split {split!r}")
    for split in SPLITS:
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
    (out / "ann").mkdir(parents=True, exist_ok=True)
    left_out: dict[str, int] = {}
    tasks = []
    for photo in photos:
        name = photo.path.name
        split = splits.get(name) if splits is not None else split_by_name(name)
        if split is None:
            left_out["not in the split file"] = left_out.get("not in the split file", 0) + 1
            continue
        key = {"source": str(photo.path)}
        tasks.append(Task(key, 0, _photo_task, (photo, split, out)))
    if progress:
        progress(len(photos) - len(tasks))
    rows = run_tasks(tasks, where, out / "photos.jsonl", {"board_mask": BOARD_MASK_VERSION},
                     progress)  # fmt: skip
    written = dict.fromkeys(SPLITS, 0)
    for r in rows:
        why = r.get("left_out") or (r.get("error") if r.get("failed") else None)
        if why:
            left_out[why] = left_out.get(why, 0) + 1
        else:
            written[r["split"]] += 1
    write_coco(out)
    write_data_yaml(out)
    return PhotoSetResult(written, left_out)


def read_split_lists(lists: list[str]) -> dict[str, str] | None:
    """`split=FILE` pairs (a set's own split: the first word of each of FILE's lines is a photo's
    file name) as a map of file name to split; None for none."""
    if not lists:
        return None
    splits: dict[str, str] = {}
    for item in lists:
        split, sep, path = item.partition("=")
        if not sep or split not in SPLITS:
            raise WastesortError(f"--split {item}: expected SPLIT=FILE, SPLIT one of {SPLITS}")
        f = Path(path)
        if not f.is_file():
            raise WastesortError(f"{f}: not found")
        for line in read_text(f, "split").splitlines():
            if line.strip():
                splits[line.split()[0]] = split
    return splits
