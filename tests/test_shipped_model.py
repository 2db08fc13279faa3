"""The shipped detector (with its mask refinement and kind classifier), run the way users run it
(onnxruntime, no torch), on freshly rendered scenes with seeds its training data never used.

The detector issue's target is recall ≥ 0.8 at mask IoU 0.5; the shipped model finds 14
of these 16 items (0.875) and names all 14 right (models/MODEL_CARD.md has the rest).
"""

import json

import imageio.v3 as iio
import numpy as np
import pytest

from test_cli import wastesort
from wastesort import stations
from wastesort.dataset.generate import SENSOR_CAMERAS
from wastesort.perceive.detector import Detector
from wastesort.perceive.onnx_model import SHIPPED_DETECTOR
from wastesort.sense.camera import RGBDCamera
from wastesort.world.config_file import station_layout

MODEL = SHIPPED_DETECTOR
RECALL_FLOOR = 0.8  # the target; the shipped model: 14 of 16
KIND_FLOOR = 0.85  # of the items found, the share named right: 14 of 14 with the kind classifier


@pytest.fixture(scope="module")
def detector():
    return Detector(MODEL)


def _frames(station: str, seed: int):
    few = {"conveyor": {"items_on_belt": 6}, "floor": {"items": 6}}.get(station, {})
    st = stations.build(station, station_layout(station, **few), seed)
    st.run(0.5)
    sc = st.scene
    for name in SENSOR_CAMERAS[station][:2]:
        cam = RGBDCamera(sc.model, name, 640, 480)
        yield cam.capture(sc.data, sc.geom_item), [it.kind for it in sc.items]
        cam.close()


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_the_shipped_model_is_small_and_loads_without_torch(detector):
    import sys

    assert MODEL.stat().st_size < 20e6
    assert "torch" not in sys.modules
    assert len(detector.names) == 12


def test_the_shipped_model_finds_the_items_in_rendered_scenes(detector):
    found, total, right_kind = 0, 0, 0
    for station, seed in (("pedestals", 7001), ("pedestals", 7002), ("conveyor", 7003)):
        for frame, kinds in _frames(station, seed):
            (dets,) = detector.detect([frame.rgb])
            for item in np.unique(frame.seg[frame.seg >= 0]):
                truth = frame.seg == item
                if truth.sum() < 150:  # a sliver at the image edge or behind another item
                    continue
                total += 1
                ious = [_iou(truth, d.mask) for d in dets]
                if ious and max(ious) >= 0.5:
                    found += 1
                    right_kind += dets[int(np.argmax(ious))].kind == kinds[item]
    assert total >= 10
    assert found / total >= RECALL_FLOOR, f"recall {found}/{total}, kind right {right_kind}"
    assert right_kind / found >= KIND_FLOOR, f"kind right {right_kind}/{found}"


def test_detect_keeps_only_items_whose_reported_score_passes_conf(tmp_path):
    frame, _ = next(_frames("pedestals", 7001))
    iio.imwrite(tmp_path / "scene.png", frame.rgb)

    def scores(conf: float) -> list[float]:
        r = wastesort("detect", str(tmp_path / "scene.png"), "--json", "--conf", str(conf))
        assert r.returncode == 0, r.stderr
        return sorted(d["score"] for d in json.loads(r.stdout)["images"][0]["detections"])

    low = scores(0.25)
    assert len(low) >= 2 and min(low) >= 0.25
    cut = (low[0] + low[1]) / 2  # between the two lowest reported scores
    assert scores(cut) == low[1:]


def test_multi_label_lists_each_item_under_its_kind_first_then_other_kinds_that_pass(detector):
    frame, _ = next(_frames("pedestals", 7001))
    many = Detector(MODEL, conf=1e-6, multi_label=True)  # so low that unlikely kinds pass
    (one,) = Detector(MODEL, conf=1e-6).detect([frame.rgb])
    (listed,) = many.detect([frame.rgb])
    first = [d for d in listed if not d.alternative]
    assert [(d.kind, d.score, d.box) for d in first] == [(d.kind, d.score, d.box) for d in one]
    others = [d for d in listed if d.alternative]
    assert others and min(d.score for d in others) >= 1e-6
    for d in others:  # an item's other kinds score below its own, on the same box
        best = next(f for f in first if f.box == d.box)
        assert d.kind != best.kind and d.score <= best.score


def test_eval_detector_scores_the_shipped_model_on_a_fresh_set(tmp_path):
    data = tmp_path / "set"
    r = wastesort("dataset", "--out", str(data), "--images", "4", "--station", "pedestals",
                  "--seed", "7004", "--workers", "1", "--max-items", "4")  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = wastesort("eval-detector", "--data", str(data), "--split", "all", "--json")
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["images"] == 4
    # A 640 × 480 frame takes tens of milliseconds (MODEL_CARD.md): not the fraction of a
    # millisecond of a frame not run, nor a figure in seconds or microseconds.
    assert 1.0 < got["latency_ms_median"] <= got["latency_ms_p95"] < 5000.0
    for key in ("box_map50", "box_map75", "mask_map50", "mask_map75", "mask_map50_95"):
        assert 0.0 <= got[key] <= 1.0, key
    # Other kinds only add chances to match an item; they take none away on so few items.
    assert got["box_map50"] >= got["box_map50_one_kind"] - 0.02
    # Found and outlined, whatever the kind: what the recall test asks, as an average precision.
    assert got["box_map50_any_kind"] >= 0.6 and got["mask_map75_any_kind"] > 0.2
    missing = wastesort("eval-detector", "--data", str(tmp_path / "none"), "--json")
    assert missing.returncode == 2 and str(tmp_path / "none") in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1


def test_only_kinds_names_every_item_one_of_them_and_finds_the_same_items(detector):
    from wastesort.errors import ConfigError
    from wastesort.world.layouts import GARBAGENET_KINDS

    frames = [f for station, seed in (("pedestals", 7001), ("conveyor", 7003))
              for f, _ in _frames(station, seed)]  # fmt: skip
    few = Detector(MODEL, only_kinds=GARBAGENET_KINDS)
    every = [d for f in frames for d in detector.detect([f.rgb])[0]]
    named = [d for f in frames for d in few.detect([f.rgb])[0]]
    assert any(d.kind not in GARBAGENET_KINDS for d in every)  # glass among the items
    assert {d.kind for d in named} <= set(GARBAGENET_KINDS)
    assert [d.box for d in named] == [d.box for d in every]  # found alike, named apart
    with pytest.raises(ConfigError, match="only_kinds"):
        Detector(MODEL, only_kinds=("banana",))
