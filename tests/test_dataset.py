"""Synthetic dataset: labels agree with the renders, splits, COCO files, resumption."""

import json
import subprocess
import sys

import imageio.v3 as imageio
import numpy as np
from pycocotools.coco import COCO
from scipy import ndimage

from wastesort.dataset.formats import image_annotations, split_of
from wastesort.dataset.sensor_effects import SensorEffects, apply
from wastesort.perceive.masks import mask_polygons, merge_polygons
from wastesort.world.taxonomy import KINDS


def test_polygon_of_a_mask_encloses_it():
    m = np.zeros((50, 60), bool)
    m[10:30, 5:25] = True
    m[35:45, 40:55] = True  # a second piece, as after occlusion
    polys = mask_polygons(m)
    assert len(polys) == 2
    merged = merge_polygons(polys)
    assert len(merged) == sum(len(p) for p in polys) + 2


def test_yolo_and_coco_labels_from_a_segmentation():
    seg = np.full((40, 40), -1, np.int32)
    seg[5:15, 5:15] = 0
    seg[20:22, 20:22] = 1  # 4 px: too small to label
    rec = image_annotations(seg, ["drink_can", "glass_jar"], "images/train/x.png")
    assert len(rec["yolo"]) == 1 and rec["yolo"][0].startswith(f"{KINDS.index('drink_can')} ")
    (ann,) = rec["annotations"]
    assert ann["bbox"] == [5.0, 5.0, 10.0, 10.0] and ann["area"] == 100


def test_split_is_80_10_10():
    splits = [split_of(i) for i in range(1000)]
    assert splits.count("train") == 800 and splits.count("val") == 100


def test_cli_generates_and_resumes(tmp_path):
    out = tmp_path / "ds"
    args = [
        sys.executable,
        "-m",
        "wastesort.cli",
        "dataset",
        "--out",
        str(out),
        "--images",
        "10",
        "--workers",
        "1",
        "--width",
        "160",
        "--height",
        "120",
        "--max-items",
        "5",
    ]
    r = subprocess.run(args, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    anns = sorted((out / "ann").glob("*.json"))
    assert len(anns) == 10
    first = {p.name: p.read_bytes() for p in (out / "images").rglob("*.png")}
    # Interrupt: lose the last image's marker and the image, then rerun the same command.
    anns[-1].unlink()
    next((out / "images").rglob(anns[-1].stem + ".png")).unlink()
    # The image before it is of the same scene, which the rerun replays without rendering it.
    kept = next((out / "images").rglob(anns[-2].stem + ".png"))
    kept_mtime = kept.stat().st_mtime_ns
    r = subprocess.run(args, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "images rendered" in r.stdout
    again = {p.name: p.read_bytes() for p in (out / "images").rglob("*.png")}
    assert kept.stat().st_mtime_ns == kept_mtime  # a finished image is not rendered again
    assert again == first  # same seed, same renders
    coco = COCO(str(out / "coco_train.json"))
    assert len(coco.getImgIds()) == 8 and len(coco.getAnnIds()) > 0
    assert len(COCO(str(out / "coco_all.json")).getImgIds()) == 10
    names = json.loads((out / "coco_train.json").read_text())["categories"]
    assert [c["name"] for c in names] == list(KINDS)


def test_bad_arguments_exit_2(tmp_path):
    for args, field in (
        (["--images", "0"], "images"),
        (["--background-share", "1.5"], "background_share"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "wastesort.cli", "dataset", "--out", str(tmp_path), *args],
            capture_output=True,
            text=True,
        )
        assert r.returncode == 2 and r.stderr.startswith(f"wastesort: {field}:")
    assert not any(tmp_path.iterdir())


def test_sensor_effects_degrade_the_image_but_not_the_items_under_a_new_background():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    seg = np.full((60, 80), -1)
    seg[20:40, 30:50] = 3
    only_bg = SensorEffects(p_blur=0, p_motion_blur=0, p_noise=0, p_gamma=0, p_jpeg=0,
                            p_background=1.0)  # fmt: skip
    out = apply(rgb, seg, np.random.default_rng(1), only_bg)
    assert out.shape == rgb.shape and out.dtype == np.uint8
    assert np.array_equal(out[seg == 3], rgb[seg == 3])
    assert np.abs(out[seg < 0].astype(int) - rgb[seg < 0]).mean() > 20
    everything = SensorEffects(1.0, (1.0, 1.0), 1.0, (5, 5), 1.0, (5.0, 5.0), 1.0, (1.2, 1.2), 1.0)
    a = apply(rgb, seg, np.random.default_rng(2), everything)
    b = apply(rgb, seg, np.random.default_rng(2), everything)
    assert np.array_equal(a, b)  # one seed, one image
    # Blur takes out most of the pixel-to-pixel contrast of a random image.
    contrast = [np.abs(np.diff(x.astype(int), axis=1)).mean() for x in (a, rgb)]
    assert contrast[0] < 0.5 * contrast[1]


def test_background_share_swaps_the_floor_and_keeps_the_items(tmp_path):
    from wastesort.dataset.generate import DatasetSpec, generate

    renders = []
    for share in (0.0, 1.0):
        out = tmp_path / f"share{share}"
        spec = DatasetSpec(out, 2, seed=4, stations=("conveyor",), width=160, height=120,
                           max_items=5, background_share=share)  # fmt: skip
        assert generate(spec)[0] == 2
        renders.append({p.name: imageio.imread(p) for p in (out / "images").rglob("*.png")})
    coco = COCO(str(tmp_path / "share0.0" / "coco_all.json"))
    for img in coco.loadImgs(coco.getImgIds()):
        name = img["file_name"].split("/")[-1]
        items = np.zeros((img["height"], img["width"]), bool)
        for a in coco.loadAnns(coco.getAnnIds(imgIds=img["id"])):
            items |= coco.annToMask(a) > 0
        diff = np.abs(renders[0][name].astype(int) - renders[1][name]).mean(-1)
        assert diff[~items].mean() > 20  # every image got another background
        # Inside the items (off their outlines, where blur mixes in the background) only the
        # later effects differ: the swap draws from their stream, so their noise is another.
        inside = ndimage.binary_erosion(items, iterations=2)
        assert inside.any() and diff[inside].mean() < diff[~items].mean() / 2
