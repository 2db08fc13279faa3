"""TACO → YOLO-seg conversion on a small annotation file written here, in TACO's format."""

import json
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import yaml

from wastesort.world.taxonomy import KINDS


def _taco(tmp_path):
    (tmp_path / "batch_1").mkdir()
    for name in ("000001.jpg", "000002.jpg"):
        iio.imwrite(tmp_path / "batch_1" / name, np.zeros((100, 200, 3), np.uint8))
    ann = {
        "images": [
            {"id": 1, "file_name": "batch_1/000001.jpg", "width": 200, "height": 100},
            {"id": 9, "file_name": "batch_1/000002.jpg", "width": 200, "height": 100},
        ],
        "categories": [
            {"id": 12, "name": "Drink can", "supercategory": "Can"},
            {"id": 59, "name": "Cigarette", "supercategory": "Cigarette"},
            {"id": 4, "name": "Clear plastic bottle", "supercategory": "Bottle"},
        ],
        "annotations": [
            {
                "id": 1,
                "image_id": 1,
                "category_id": 12,
                "segmentation": [[20, 10, 60, 10, 60, 50, 20, 50]],
                "bbox": [20, 10, 40, 40],
            },
            {
                "id": 2,
                "image_id": 1,
                "category_id": 59,
                "segmentation": [[0, 0, 5, 0, 5, 5]],
                "bbox": [0, 0, 5, 5],
            },
            {
                "id": 3,
                "image_id": 9,
                "category_id": 4,
                "segmentation": [[100, 20, 150, 20, 150, 90]],
                "bbox": [100, 20, 50, 70],
            },
        ],
    }
    p = tmp_path / "annotations.json"
    p.write_text(json.dumps(ann))
    return p


def test_taco_convert_maps_categories_to_our_kinds(tmp_path):
    ann = _taco(tmp_path)
    out = tmp_path / "yolo"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "wastesort.cli",
            "taco-convert",
            str(ann),
            "--images",
            str(tmp_path),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "Cigarette (1)" in r.stdout  # no kind of ours: dropped and said
    train = (out / "labels" / "train" / "batch_1_000001.txt").read_text().split()
    assert train[0] == str(KINDS.index("drink_can"))
    np.testing.assert_allclose([float(v) for v in train[1:5]], [0.1, 0.1, 0.3, 0.1])
    test = (out / "labels" / "test" / "batch_1_000002.txt").read_text().split()
    assert test[0] == str(KINDS.index("plastic_bottle"))
    for split, name in (("train", "000001.jpg"), ("test", "000002.jpg")):  # linked to its source
        link = out / "images" / split / f"batch_1_{name}"
        assert link.resolve() == (tmp_path / "batch_1" / name).resolve()
    data = yaml.safe_load((out / "data.yaml").read_text())
    assert data["path"] == str(out.resolve()) and data["names"] == dict(enumerate(KINDS))


def test_taco_convert_bad_file_is_exit_2(tmp_path):
    bad = tmp_path / "a.json"
    bad.write_text("{}")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "wastesort.cli",
            "taco-convert",
            str(bad),
            "--images",
            str(tmp_path),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "a.json" in r.stderr and "Traceback" not in r.stderr


def test_detect_without_a_model_is_exit_2(tmp_path):
    img = tmp_path / "x.png"
    iio.imwrite(img, np.zeros((20, 20, 3), np.uint8))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "wastesort.cli",
            "detect",
            str(img),
            "--model",
            str(tmp_path / "missing.onnx"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "missing.onnx" in r.stderr
