"""The kind classifier's patches, the patch export it trains on, and its runtime checks."""

import json
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from wastesort.errors import WastesortError
from wastesort.perceive.kind_classifier import KindClassifier
from wastesort.perceive.kind_crops import FADE, MARGIN, PAD_GREY, item_crop
from wastesort.perceive.onnx_model import SHIPPED_DETECTOR, SHIPPED_KINDS_MODEL
from wastesort.world.taxonomy import KINDS

DETECTOR = SHIPPED_DETECTOR


def test_a_patch_centres_the_box_pads_with_grey_and_fades_what_is_off_the_mask():
    rgb = np.zeros((100, 200, 3), np.uint8)
    rgb[:, :] = 200  # bright background
    rgb[40:60, 0:40] = 30  # a dark item at the left edge, 40 × 20 px
    mask = np.zeros((100, 200), bool)
    mask[40:60, 0:40] = True
    patch = item_crop(rgb, (0, 40, 40, 60), mask, 64)
    assert patch.shape == (64, 64, 3) and patch.dtype == np.uint8
    item_px = 64 / (1 + 2 * MARGIN)  # the box's longer side spans this much of the patch
    row = patch[32, :, 0]
    dark = np.nonzero(row < 40)[0]
    assert abs((dark.max() - dark.min() + 1) - item_px) <= 2
    assert row[0] == PAD_GREY  # left of the image: padding
    faded = round(200 * (1 - FADE) + PAD_GREY * FADE)
    assert abs(int(patch[5, 40, 0]) - faded) <= 1  # background above the item: faded
    assert (item_crop(rgb, (0, 40, 40, 60), None, 64)[5, 40] == 200).all()  # no mask, no fade


def _tiny_set(root: Path) -> None:
    """One 80 × 60 image per split with two items, in `wastesort dataset`'s COCO layout."""
    cats = [{"id": i + 1, "name": k} for i, k in enumerate(KINDS)]
    for split in ("train", "val"):
        (root / "images" / split).mkdir(parents=True)
        rgb = np.full((60, 80, 3), 90, np.uint8)
        rgb[10:30, 10:30], rgb[35:50, 40:70] = (200, 30, 30), (30, 200, 30)
        iio.imwrite(root / "images" / split / "a.png", rgb)
        anns = [
            {"id": 1, "image_id": 1, "category_id": 1, "bbox": [10, 10, 20, 20], "area": 400,
             "segmentation": [[10, 10, 30, 10, 30, 30, 10, 30]], "iscrowd": 0},
            {"id": 2, "image_id": 1, "category_id": 5, "bbox": [40, 35, 30, 15], "area": 450,
             "segmentation": [[40, 35, 70, 35, 70, 50, 40, 50]], "iscrowd": 0},
        ]  # fmt: skip
        img = {"id": 1, "file_name": f"images/{split}/a.png", "width": 80, "height": 60}
        coco = {"images": [img], "annotations": anns, "categories": cats}
        (root / f"coco_{split}.json").write_text(json.dumps(coco))


def test_kind_crops_cuts_jittered_patches_per_kind_and_resumes(tmp_path):
    _tiny_set(tmp_path / "ds")
    out = tmp_path / "crops"
    args = [sys.executable, "-m", "wastesort.cli", "kind-crops", "--data", str(tmp_path / "ds"),
            "--out", str(out), "--size", "32", "--jitters", "3"]  # fmt: skip
    r = subprocess.run(args, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    train = sorted(p.relative_to(out).as_posix() for p in (out / "train").rglob("*.png"))
    assert len(train) == 6 and sum(p.startswith(f"train/{KINDS[4]}/") for p in train) == 3
    assert len(list((out / "val").rglob("*.png"))) == 2
    patches = [iio.imread(out / p) for p in train if p.startswith(f"train/{KINDS[0]}/")]
    assert patches[0].shape == (32, 32, 3)
    assert not np.array_equal(patches[0], patches[1])  # each jitter cuts a different box
    first = {p: (out / p).read_bytes() for p in train}
    r = subprocess.run(args, capture_output=True, text=True)
    assert r.returncode == 0 and "0 patches written" in r.stdout
    assert {p: (out / p).read_bytes() for p in train} == first


def test_kind_crops_names_a_folder_that_is_not_a_dataset(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "wastesort.cli", "kind-crops", "--data", str(tmp_path),
         "--out", str(tmp_path / "c")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 2 and "coco_train.json" in r.stderr and r.stderr.count("\n") == 1


def test_the_classifier_refuses_a_detector_and_a_missing_file(tmp_path):
    with pytest.raises(WastesortError, match="not a kind classifier"):
        KindClassifier(DETECTOR)
    with pytest.raises(WastesortError, match="not found"):
        KindClassifier(tmp_path / "none.onnx")


def test_the_shipped_classifier_is_small_and_gives_a_distribution_per_box():
    assert SHIPPED_KINDS_MODEL.stat().st_size < 20e6
    kc = KindClassifier(SHIPPED_KINDS_MODEL)
    rgb = np.full((120, 160, 3), 100, np.uint8)
    boxes = [(10, 10, 50, 40), (60, 60, 150, 118)]
    p = kc.probabilities(kc.patches(rgb, boxes, [None, None]))
    assert p.shape == (2, len(KINDS)) and np.allclose(p.sum(1), 1, atol=1e-4)
    assert kc.probabilities(kc.patches(rgb, [], [])).shape == (0, len(KINDS))


def test_the_mirrored_reading_averages_a_patch_and_its_mirror_image():
    rng = np.random.default_rng(3)
    patches = rng.integers(0, 255, (3, 64, 64, 3), np.uint8)
    plain = KindClassifier(SHIPPED_KINDS_MODEL, mirrored=False)
    both = KindClassifier(SHIPPED_KINDS_MODEL).probabilities(patches)
    mirror = plain.probabilities(np.ascontiguousarray(patches[:, :, ::-1]))
    np.testing.assert_allclose(both, (plain.probabilities(patches) + mirror) / 2, atol=1e-5)
    assert not np.allclose(mirror, plain.probabilities(patches), atol=1e-3)  # it reads both


def test_detect_names_a_missing_kind_classifier_in_one_line(tmp_path):
    img = tmp_path / "x.png"
    iio.imwrite(img, np.zeros((20, 20, 3), np.uint8))
    args = [sys.executable, "-m", "wastesort.cli", "detect", str(img), "--json"]
    r = subprocess.run(
        args + ["--kinds", str(tmp_path / "gone.onnx")], capture_output=True, text=True
    )
    assert r.returncode == 2 and "gone.onnx" in r.stderr and r.stderr.count("\n") == 1
    r = subprocess.run(args + ["--kinds", "detector"], capture_output=True, text=True)
    assert r.returncode == 0 and json.loads(r.stdout)["images"][0]["detections"] == []
