"""Runtime decoding of a YOLO-seg output, on hand-made tensors with known answers."""

import cv2
import numpy as np
import pytest

from wastesort.errors import ConfigError, WastesortError
from wastesort.perceive.detector import Detector, Letterbox, decode, instance_masks, letterbox, nms

C = 12


def _candidates(rows):
    """rows of (cx, cy, w, h, class, score, proto index) → a (4 + C + 32, N) output."""
    out = np.zeros((4 + C + 32, len(rows)), np.float32)
    for j, (cx, cy, w, h, c, s, p) in enumerate(rows):
        out[:4, j] = cx, cy, w, h
        out[4 + c, j] = s
        out[4 + C + p, j] = 8.0  # strongly selects prototype p
    return out


def test_decode_keeps_the_best_of_overlaps_per_class_and_drops_low_scores():
    out0 = _candidates(
        [
            (50, 50, 20, 20, 3, 0.9, 0),
            (52, 50, 20, 20, 3, 0.8, 0),  # same object, lower score: suppressed
            (52, 50, 20, 20, 5, 0.7, 1),  # overlapping but another class: kept
            (150, 100, 40, 10, 0, 0.6, 2),
            (10, 10, 5, 5, 1, 0.1, 3),  # below conf
        ]
    )
    boxes, scores, cls, coeffs = decode(out0, C, conf=0.25, iou=0.5)
    assert cls.tolist() == [3, 5, 0]
    np.testing.assert_allclose(scores, [0.9, 0.7, 0.6], rtol=1e-6)
    np.testing.assert_allclose(boxes[0], [40, 40, 60, 60])
    np.testing.assert_allclose(boxes[2], [130, 95, 170, 105])
    assert coeffs.shape == (3, 32)


def test_agnostic_decode_scores_the_chance_of_any_item_and_suppresses_across_classes():
    out0 = _candidates([(50, 50, 20, 20, 3, 0.2, 0), (52, 50, 20, 20, 5, 0.5, 1)])
    out0[4 + 7, 0] = 0.2  # the first candidate's evidence is split over two kinds
    boxes, scores, cls, _ = decode(out0, C, conf=0.25, iou=0.5, agnostic=True)
    assert cls.tolist() == [5]  # the overlap of another class is suppressed
    np.testing.assert_allclose(scores, [0.5], rtol=1e-6)
    boxes, scores, cls, _ = decode(out0[:, :1], C, conf=0.25, iou=0.5, agnostic=True)
    np.testing.assert_allclose(scores, [1 - 0.8 * 0.8], rtol=1e-6)  # kept, though each is < 0.25
    assert len(decode(out0[:, :1], C, conf=0.25, iou=0.5)[0]) == 0  # class-aware: dropped


def test_nms_suppresses_by_iou():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [20, 20, 30, 30]], float)
    assert nms(boxes, np.array([0.5, 0.9, 0.3]), 0.5).tolist() == [1, 2]


def test_masks_are_cropped_to_their_box_and_unletterboxed():
    image = np.zeros((120, 160, 3), np.uint8)
    padded, lb = letterbox(image, 320)
    assert padded.shape == (256, 320, 3) and lb.scale == 2.0
    protos = np.full((32, 64, 80), -5.0, np.float32)
    protos[0] = 5.0  # prototype 0 is "on" everywhere; the box crop must shape it
    coeffs = np.zeros((1, 32), np.float32)
    coeffs[0, 0] = 1.0
    box_in = np.array([[40.0, 40.0, 120.0, 80.0]])  # input pixels = 2 × original
    (m,) = instance_masks(coeffs, protos, box_in, Letterbox(2.0, (256, 320), (120, 160)))
    assert m.shape == (120, 160)
    ys, xs = np.nonzero(m)
    # Cut at full resolution, the mask fills the box to the pixel: x 20..59, y 20..39.
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == (20, 59, 20, 39)
    assert m.sum() == 40 * 20


def test_missing_and_corrupt_model_files_are_one_line_errors(tmp_path):
    with pytest.raises(WastesortError, match="not found"):
        Detector(tmp_path / "none.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx model")
    with pytest.raises(WastesortError) as e:
        Detector(bad)
    assert "bad.onnx" in str(e.value) and "\n" not in str(e.value)
    assert issubclass(ConfigError, WastesortError)


def test_train_without_the_train_extra_says_how_to_get_it(tmp_path):
    import importlib.util
    import subprocess
    import sys

    if importlib.util.find_spec("ultralytics") is not None:
        pytest.skip("the train extra is installed here")
    (tmp_path / "data.yaml").write_text("names: {0: drink_can}\n")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "wastesort.cli",
            "train",
            "--data",
            str(tmp_path),
            "--epochs",
            "1",
            "--out",
            str(tmp_path / "m.onnx"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "[train]" in r.stderr


def test_an_empty_scene_gives_no_detections_not_an_error():
    boxes, scores, cls, coeffs = decode(np.zeros((4 + C + 32, 50), np.float32), C, 0.25, 0.5)
    assert len(boxes) == len(scores) == len(cls) == len(coeffs) == 0
    masks = instance_masks(
        coeffs, np.zeros((32, 8, 8), np.float32), boxes, Letterbox(1.0, (32, 32), (30, 30))
    )
    assert masks.shape == (0, 30, 30)


def test_several_datasets_pool_into_one_data_yaml(tmp_path):
    import yaml

    from wastesort.perceive.train import combined_data_yaml

    names = {0: "drink_can", 1: "food_can"}
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "data.yaml").write_text(yaml.safe_dump({"names": names}))
    assert combined_data_yaml([tmp_path / "a"], tmp_path / "w") == tmp_path / "a" / "data.yaml"
    pooled = yaml.safe_load(
        combined_data_yaml([tmp_path / "a", tmp_path / "b"], tmp_path / "w").read_text()
    )
    assert pooled["train"] == [str(tmp_path / d / "images" / "train") for d in ("a", "b")]
    assert pooled["names"] == names
    (tmp_path / "b" / "data.yaml").write_text(yaml.safe_dump({"names": {0: "paper_cup"}}))
    with pytest.raises(WastesortError, match="classes differ"):
        combined_data_yaml([tmp_path / "a", tmp_path / "b"], tmp_path / "w")
    with pytest.raises(WastesortError, match="c/data.yaml"):
        combined_data_yaml([tmp_path / "a", tmp_path / "c"], tmp_path / "w")


def test_refinement_moves_a_coarse_mask_onto_the_items_edges():
    from wastesort.perceive.mask_refine import refine_mask

    rng = np.random.default_rng(0)
    rgb = rng.integers(90, 110, (120, 160, 3)).astype(np.uint8)  # textured grey floor
    truth = np.zeros((120, 160), bool)
    truth[40:70, 50:95] = True
    rgb[truth] = (200, 60, 40)
    # What 8-px prototypes give: the outline rounded and a few pixels off on every side.
    coarse = np.zeros_like(truth)
    cv2.ellipse(coarse.view(np.uint8), (73, 56), (26, 18), 0, 0, 360, 1, -1)
    iou = lambda a: (a & truth).sum() / (a | truth).sum()  # noqa: E731
    refined, box = refine_mask(rgb, coarse, (47.0, 38.0, 99.0, 74.0))
    assert iou(coarse) < 0.8 and iou(refined) > 0.92  # this image: 0.79 and 0.94
    assert np.allclose(box, (50, 40, 95, 70), atol=3)  # the refined outline's box
    tiny = np.zeros_like(truth)
    tiny[0, 0] = True
    assert refine_mask(rgb, tiny, (0.0, 0.0, 1.0, 1.0))[0] is tiny  # too small to model: as it was
    # An item's outline does not depend on what was refined before it (GrabCut's k-means).
    noisy = np.random.default_rng(0).integers(0, 255, rgb.shape).astype(np.uint8)
    noisy[truth] = np.random.default_rng(1).integers(100, 255, (truth.sum(), 3))
    again = [refine_mask(noisy, coarse, (47.0, 38.0, 99.0, 74.0))[0] for _ in range(4)]
    assert all((a == again[0]).all() for a in again)
