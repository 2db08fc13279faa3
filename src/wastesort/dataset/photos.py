"""Real photographs of waste, as users keep them: a folder per material, or a CSV of path and
material, each photo read with the checks a folder of strangers' files needs.

A photo that cannot be used (not an image, empty, over MAX_PIXELS) gives one line naming it and
is left out; a greyscale photo is read as grey RGB and an alpha channel is dropped, each with
its line. A listing with no photos, or a class folder or CSV material that names no material,
is the user's error (exit 2).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wastesort.errors import ConfigError, WastesortError
from wastesort.text_files import read_text
from wastesort.world.taxonomy import Material

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff")
MAX_PIXELS = 50_000_000
# Folder names that sets use for a material of ours: TrashNet's "trash" is what no bin of a
# material takes.
MATERIAL_ALIASES = {m.value: m for m in Material} | {"trash": Material.OTHER}


@dataclass(frozen=True)
class Photo:
    path: Path
    material: Material


@dataclass(frozen=True)
class PhotoRead:
    """A photo's pixels, or None and why not; `note` says what was changed to read it."""

    rgb: np.ndarray | None
    problem: str | None = None
    note: str | None = None


def material_named(name: str, where: str) -> Material:
    try:
        return MATERIAL_ALIASES[name.strip().lower()]
    except KeyError:
        known = ", ".join(MATERIAL_ALIASES)
        raise WastesortError(f"{where}: {name!r} is no material; known: {known}") from None


def list_photos(folder: Path, labels: Path | None = None) -> list[Photo]:
    """The photos under `folder`, each with its material: from `labels` (a CSV of path,
    material; paths relative to the CSV's folder unless absolute) or from the name of the
    subfolder each photo is in. Sorted by path, so runs over a folder are repeatable."""
    if labels is not None:
        photos = _from_csv(labels)
    else:
        if not folder.is_dir():
            raise WastesortError(f"{folder}: not a folder")
        photos = []
        for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
            material = material_named(sub.name, str(sub))
            photos += [
                Photo(p, material)
                for p in sorted(sub.rglob("*"))
                if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES
            ]
    if not photos:
        raise WastesortError(
            f"{labels or folder}: no photos ({', '.join(PHOTO_SUFFIXES)}) in a folder per material"
        )
    return sorted(photos, key=lambda p: str(p.path))


def _from_csv(labels: Path) -> list[Photo]:
    if not labels.is_file():
        raise WastesortError(f"{labels}: not found")
    photos = []
    rows = csv.reader(io.StringIO(read_text(labels, "labels"), newline=""))
    for line, row in enumerate(rows, start=1):
        if not row or row[0].startswith("#") or (line == 1 and row[0].lower() == "path"):
            continue
        if len(row) < 2:
            raise ConfigError(f"line {line}", "expected path,material", str(labels))
        path = Path(row[0])
        path = path if path.is_absolute() else labels.parent / path
        photos.append(Photo(path, material_named(row[1], f"{labels}: line {line}")))
    return photos


def read_photo(path: Path) -> PhotoRead:
    """The photo as (H, W, 3) uint8 RGB, or why it cannot be used. The size is read from the
    header before the pixels, so a 30,000 × 30,000 file is refused without being decoded."""
    from PIL import Image, UnidentifiedImageError

    try:
        if path.stat().st_size == 0:
            return PhotoRead(None, "empty file")
        with Image.open(path) as im:
            w, h = im.size
            if w * h > MAX_PIXELS:
                return PhotoRead(None, f"{w} × {h} is over {MAX_PIXELS // 1_000_000} MP")
            if w == 0 or h == 0:
                return PhotoRead(None, "no pixels")
            mode = im.mode
            rgb = np.asarray(im.convert("RGB"), dtype=np.uint8)
    except Image.DecompressionBombError:
        return PhotoRead(None, f"over {MAX_PIXELS // 1_000_000} MP")
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as e:
        return PhotoRead(None, f"not a readable image ({type(e).__name__})")
    note = None
    if mode in ("L", "LA", "1", "I", "I;16", "F"):
        note = "greyscale, read as grey RGB"
    elif "A" in mode or mode == "P" and "transparency" in getattr(im, "info", {}):
        note = "alpha channel dropped"
    return PhotoRead(rgb, note=note)
