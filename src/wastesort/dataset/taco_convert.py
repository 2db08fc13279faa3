"""TACO's COCO annotations → YOLO-seg labels in our taxonomy, for users who have TACO's images.

Each TACO category maps to one of our kinds (`world.taco.TACO_TO_KIND`); annotations of
categories with no kind of ours are dropped and counted. Images are linked, not copied, and split
80/10/10 by image id like our own sets.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from wastesort.errors import WastesortError
from wastesort.text_files import read_text
from wastesort.world.taco import taco_kind
from wastesort.world.taxonomy import KINDS

from .formats import split_of, write_data_yaml


@dataclass(frozen=True)
class ConvertResult:
    images: int
    labels: int
    dropped: Counter  # TACO category name → annotations with no kind of ours


def convert(annotations: Path, images_dir: Path, out: Path) -> ConvertResult:
    try:
        coco = json.loads(read_text(annotations, "annotations"))
        cats = {c["id"]: c["name"] for c in coco["categories"]}
        images = {im["id"]: im for im in coco["images"]}
        anns = coco["annotations"]
    except FileNotFoundError:
        raise WastesortError(f"{annotations}: not found") from None
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise WastesortError(f"{annotations}: not a COCO annotation file ({e})") from None
    lines: dict[int, list[str]] = {i: [] for i in images}
    dropped: Counter = Counter()
    for a in anns:
        kind = taco_kind(cats.get(a["category_id"], ""))
        im = images.get(a["image_id"])
        if kind is None or im is None or not a.get("segmentation"):
            dropped[cats.get(a["category_id"], "?")] += 1
            continue
        poly = max(a["segmentation"], key=len)  # TACO polygons; the largest piece stands for all
        w, h = im["width"], im["height"]
        xy = " ".join(f"{v / (w if k % 2 == 0 else h):.5f}" for k, v in enumerate(poly))
        lines[im["id"]].append(f"{KINDS.index(kind)} {xy}")
    n_labels = 0
    for image_id, im in images.items():
        src = images_dir / im["file_name"]
        if not src.is_file():
            raise WastesortError(f"{src}: image listed in {annotations.name} not found")
        split = split_of(image_id)
        stem = im["file_name"].replace("/", "_").rsplit(".", 1)[0]
        dst = out / "images" / split / (stem + src.suffix.lower())
        dst.parent.mkdir(parents=True, exist_ok=True)
        if not dst.exists():
            os.symlink(src.resolve(), dst)
        lbl = out / "labels" / split / f"{stem}.txt"
        lbl.parent.mkdir(parents=True, exist_ok=True)
        lbl.write_text("".join(line + "\n" for line in lines[image_id]))
        n_labels += len(lines[image_id])
    write_data_yaml(out)
    return ConvertResult(len(images), n_labels, dropped)
