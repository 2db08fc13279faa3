"""Real photos through the runtime exactly as `wastesort detect` runs it: is an item found, and is
the top detection's material the photo's?

A photo counts as found when a detection's score reaches `conf` (what `detect` shows); the top
detection is the one scored highest. `material_accuracy` is over every photo read (a photo with
nothing found is a wrong answer), `material_accuracy_found` over those with a find.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wastesort import atomic
from wastesort.dataset.photos import Photo, read_photo
from wastesort.perceive.detector import Detector
from wastesort.world.taxonomy import Material

from .grasp import wilson95

NOTHING = "nothing found"


@dataclass(frozen=True)
class PhotoOutcome:
    path: str
    material: str
    found: bool
    predicted: str  # the top detection's material, or NOTHING
    score: float
    problem: str | None = None  # why the photo was not read
    note: str | None = None  # what was changed to read it


def evaluate_photo(detector: Detector, photo: Photo, conf: float) -> PhotoOutcome:
    read = read_photo(photo.path)
    if read.rgb is None:
        return PhotoOutcome(str(photo.path), photo.material.value, False, NOTHING, 0.0,
                            problem=read.problem)  # fmt: skip
    (found,) = detector.detect([read.rgb])
    shown = [d for d in found if d.score >= conf]
    top = max(shown, key=lambda d: d.score, default=None)
    return PhotoOutcome(
        str(photo.path), photo.material.value, top is not None,
        top.material.value if top else NOTHING, round(top.score, 4) if top else 0.0,
        note=read.note,
    )  # fmt: skip


def summarise(outcomes: list[PhotoOutcome]) -> dict:
    read = [o for o in outcomes if o.problem is None]
    n = len(read)
    found = sum(o.found for o in read)
    right = sum(o.predicted == o.material for o in read)
    per_class = {}
    for m in Material:
        mine = [o for o in read if o.material == m.value]
        if mine:
            k = sum(o.predicted == o.material for o in mine)
            per_class[m.value] = {
                "photos": len(mine),
                "found": sum(o.found for o in mine),
                "right": k,
                "accuracy": round(k / len(mine), 4),
            }
    truths = [m.value for m in Material if m.value in per_class]
    predicted = [m.value for m in Material] + [NOTHING]
    confusion = [[sum(o.material == t and o.predicted == p for o in read) for p in predicted]
                 for t in truths]  # fmt: skip
    return {
        "images": len(outcomes),
        "unreadable": len(outcomes) - n,
        "found_rate": round(found / n, 4) if n else 0.0,
        "found_rate_ci95": wilson95(found, n),
        "material_accuracy": round(right / n, 4) if n else 0.0,
        "material_accuracy_ci95": wilson95(right, n),
        "material_accuracy_found": round(right / found, 4) if found else 0.0,
        "per_class": per_class,
        "confusion": {"truth": truths, "predicted": predicted, "counts": confusion},
    }


def confusion_png(summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = summary["confusion"]
    counts = np.array(c["counts"], float)
    share = counts / np.maximum(counts.sum(1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(1.1 * len(c["predicted"]) + 2, 0.8 * len(c["truth"]) + 2))
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    for i in range(counts.shape[0]):
        for j in range(counts.shape[1]):
            if counts[i, j]:
                ax.text(j, i, int(counts[i, j]), ha="center", va="center",
                        color="white" if share[i, j] > 0.5 else "black")  # fmt: skip
    ax.set_xticks(range(len(c["predicted"])), c["predicted"], rotation=30, ha="right")
    ax.set_yticks(range(len(c["truth"])), c["truth"])
    ax.set_xlabel("top detection's material")
    ax.set_ylabel("photo's material")
    ax.set_title(
        f"{summary['images']} photos: found {summary['found_rate']:.2f}, "
        f"material {summary['material_accuracy']:.2f}"
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.replacing(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def write_outcomes(outcomes: list[PhotoOutcome], summary: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    rows = "".join(json.dumps(o.__dict__) + "\n" for o in outcomes)
    atomic.write_text(out / "photos.jsonl", rows)
    atomic.write_text(out / "summary.json", json.dumps(summary, indent=1))
    confusion_png(summary, out / "confusion.png")
