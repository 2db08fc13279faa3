"""Real photos as users keep them: listing, reading with the checks a folder of strangers' files
needs, the board outline that makes a detection set of them, and `eval-materials` end to end on
the shipped models. The photos here are drawn (a board with uneven light, an item on it): real
photo sets stay outside the repository."""

import json
import struct
import subprocess
import sys
import zlib

import cv2
import imageio.v3 as iio
import numpy as np
import pytest

from wastesort.dataset.photo_set import board_item_mask, read_split_lists, write_photo_set
from wastesort.dataset.photos import list_photos, read_photo
from wastesort.errors import WastesortError
from wastesort.perceive.detector import Detector
from wastesort.perceive.material_classifier import MATERIALS, MaterialClassifier
from wastesort.perceive.onnx_model import SHIPPED_KINDS_MODEL, SHIPPED_MATERIALS_MODEL
from wastesort.tasks import Where
from wastesort.world.taxonomy import Material


def board_photo(seed: int, colour=(200, 40, 30), size=(384, 512), item: bool = True):
    """(rgb, true mask): a pale board lit unevenly (brighter to one corner, warmer to one side)
    with one item, an ellipse of `colour` with a darker band (none if not `item`)."""
    rng = np.random.default_rng(seed)
    h, w = size
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    light = 0.8 + 0.25 * (xx * rng.uniform(0.5, 1) + yy * rng.uniform(0, 0.5))
    board = np.stack([220 * light + 15 * xx, 215 * light, 205 * light - 10 * xx], -1)
    board += rng.normal(0, 2.0, board.shape)
    mask = np.zeros((h, w), np.uint8)
    centre = (int(w * rng.uniform(0.35, 0.65)), int(h * rng.uniform(0.35, 0.65)))
    axes = (int(w * rng.uniform(0.12, 0.25)), int(h * rng.uniform(0.12, 0.3)))
    if item:
        cv2.ellipse(mask, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    item = np.array(colour, float) * (0.85 + 0.15 * xx[..., None])
    item[np.abs(yy - centre[1] / max(h, w)) < 0.02] *= 0.5
    rgb = np.where(mask[..., None] > 0, item, board)
    return np.clip(rgb, 0, 255).astype(np.uint8), mask.astype(bool)


def png_header_only(path, w: int, h: int) -> None:
    """A PNG whose header claims w × h pixels and whose data is one empty chunk."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(
            ">I", zlib.crc32(kind + data) & 0xFFFFFFFF
        )

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b""))
        + chunk(b"IEND", b"")
    )  # fmt: skip


def photo_folder(root, per_class: dict[str, int]):
    for name, n in per_class.items():
        (root / name).mkdir(parents=True)
        for i in range(n):
            rgb, _ = board_photo(100 * len(name) + i)
            iio.imwrite(root / name / f"{name}{i}.jpg", rgb, quality=92)
    return root


def test_photos_are_listed_by_material_folder_with_trashnets_trash_as_other(tmp_path):
    photo_folder(tmp_path, {"glass": 2, "trash": 1, "cardboard": 1})
    (tmp_path / "glass" / "notes.txt").write_text("not a photo")
    photos = list_photos(tmp_path)
    assert [(p.path.name, p.material) for p in photos] == [
        ("cardboard0.jpg", Material.CARDBOARD), ("glass0.jpg", Material.GLASS),
        ("glass1.jpg", Material.GLASS), ("trash0.jpg", Material.OTHER),
    ]  # fmt: skip


def test_a_csv_of_path_and_material_lists_photos_relative_to_its_folder(tmp_path):
    photo_folder(tmp_path / "p", {"metal": 2})
    csv = tmp_path / "labels.csv"
    csv.write_text("path,material\np/metal/metal1.jpg,plastic\np/metal/metal0.jpg,Metal\n")
    photos = list_photos(tmp_path, csv)
    assert [(p.path.name, p.material) for p in photos] == [
        ("metal0.jpg", Material.METAL), ("metal1.jpg", Material.PLASTIC)]  # fmt: skip
    csv.write_text("p/metal/metal0.jpg,wood\n")
    with pytest.raises(WastesortError, match="labels.csv: line 1: 'wood' is no material"):
        list_photos(tmp_path, csv)


def test_an_unknown_class_folder_or_no_photos_is_the_users_error(tmp_path):
    photo_folder(tmp_path / "a", {"glass": 1, "styrofoam": 1})
    with pytest.raises(WastesortError, match="styrofoam"):
        list_photos(tmp_path / "a")
    (tmp_path / "b" / "glass").mkdir(parents=True)
    with pytest.raises(WastesortError, match="no photos"):
        list_photos(tmp_path / "b")


def test_bad_photos_are_refused_by_name_and_greyscale_or_alpha_are_read(tmp_path):
    (tmp_path / "empty.jpg").write_bytes(b"")
    (tmp_path / "text.jpg").write_text("hello")
    png_header_only(tmp_path / "huge.png", 30_000, 30_000)
    assert read_photo(tmp_path / "empty.jpg").problem == "empty file"
    assert "not a readable image" in read_photo(tmp_path / "text.jpg").problem
    assert "over 50 MP" in read_photo(tmp_path / "huge.png").problem
    rgb, _ = board_photo(0, size=(60, 80))
    iio.imwrite(tmp_path / "grey.png", rgb[..., 0])
    iio.imwrite(tmp_path / "alpha.png", np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]))
    grey, alpha = read_photo(tmp_path / "grey.png"), read_photo(tmp_path / "alpha.png")
    assert grey.rgb.shape == (60, 80, 3) and (grey.rgb[..., 0] == grey.rgb[..., 2]).all()
    assert "greyscale" in grey.note
    assert alpha.rgb.shape == (60, 80, 3) and "alpha" in alpha.note
    np.testing.assert_array_equal(alpha.rgb, rgb)


@pytest.mark.parametrize("seed", range(4))
def test_the_board_outline_finds_the_item_under_uneven_light(seed):
    rgb, truth = board_photo(seed)
    mask = board_item_mask(rgb)
    iou = (mask & truth).sum() / (mask | truth).sum()
    assert iou > 0.9, iou
    board_item_mask(board_photo(seed + 7)[0])  # another photo's GrabCut in between
    assert (board_item_mask(rgb) == mask).all(), "the outline depends on what ran before"


def test_a_bare_board_has_no_item():
    for seed in range(3):
        board, _ = board_photo(seed, item=False)
        assert board_item_mask(board) is None


def test_a_photo_set_follows_the_given_split_and_resumes(tmp_path):
    photo_folder(tmp_path / "p", {"glass": 2, "paper": 1, "trash": 1})
    (tmp_path / "train.txt").write_text("glass0.jpg 1\npaper0.jpg 2\ntrash0.jpg 6\n")
    (tmp_path / "test.txt").write_text("glass1.jpg 1\n")
    splits = read_split_lists([f"train={tmp_path / 'train.txt'}", f"test={tmp_path / 'test.txt'}"])
    out = tmp_path / "set"
    r = write_photo_set(list_photos(tmp_path / "p"), out, splits, Where())
    assert r.written == {"train": 3, "val": 0, "test": 1} and r.left_out == {}
    rows = [json.loads(x) for x in (out / "photos.jsonl").read_text().splitlines()]
    assert sorted((x["material"], x["split"]) for x in rows) == [
        ("glass", "test"), ("glass", "train"), ("other", "train"), ("paper", "train")]
    coco = json.loads((out / "coco_train.json").read_text())
    assert len(coco["images"]) == 3 and len(coco["annotations"]) == 3
    label = (out / "labels" / "test" / "glass_glass1.txt").read_text().split()
    assert label[0] == "4" and len(label) > 7  # glass_bottle's class, then a polygon
    again = write_photo_set(list_photos(tmp_path / "p"), out, splits, Where())
    assert again == r and len((out / "photos.jsonl").read_text().splitlines()) == 4
    with pytest.raises(WastesortError, match="SPLIT=FILE"):
        read_split_lists(["holdout=x.txt"])


def test_training_reads_photo_boxes_by_split_and_never_a_test_photo(tmp_path):
    from wastesort.perceive.train_materials import MaterialTrainSpec, augmented, gather

    photo_folder(tmp_path / "p", {"metal": 2, "cardboard": 1})
    (tmp_path / "test.txt").write_text("metal1.jpg\n")
    (tmp_path / "train.txt").write_text("metal0.jpg\ncardboard0.jpg\n")
    splits = read_split_lists([f"train={tmp_path / 'train.txt'}", f"test={tmp_path / 'test.txt'}"])
    write_photo_set(list_photos(tmp_path / "p"), tmp_path / "set", splits, Where())
    spec = MaterialTrainSpec(photo_sets=(tmp_path / "set",))
    train = gather(spec, "train")
    assert sorted(MATERIALS[i].value for i in train.labels) == ["cardboard", "metal"]
    assert all(train.real) and not any("metal1" in p.name for p in train.images)
    assert gather(spec, "val").labels == []
    x, y, w, h = train.boxes[train.images.index(tmp_path / "set/images/train/metal_metal0.jpg")]
    ys, xs = np.nonzero(board_photo(100 * len("metal"))[1])
    assert abs(x - xs.min()) < 6 and abs(x + w - xs.max()) < 6 and abs(y - ys.min()) < 6
    a = augmented(board_photo(0)[0][:64, :64], np.random.default_rng(0))
    assert a.shape == (64, 64, 3) and a.dtype == np.float32 and 0 <= a.min() <= a.max() <= 1
    with pytest.raises(WastesortError, match="photos.jsonl"):
        MaterialTrainSpec(photo_sets=(tmp_path,)).validate()


def test_the_material_classifier_names_materials_and_refuses_a_kind_classifier():
    mc = MaterialClassifier(SHIPPED_MATERIALS_MODEL)
    rgb, truth = board_photo(1)
    ys, xs = np.nonzero(truth)
    p = mc.probabilities(mc.patches(rgb, [(xs.min(), ys.min(), xs.max(), ys.max())]))
    assert p.shape == (1, len(MATERIALS)) and abs(p.sum() - 1) < 1e-4
    assert mc.probabilities(mc.patches(rgb, [])).shape == (0, len(MATERIALS))
    with pytest.raises(WastesortError, match="not a material classifier"):
        MaterialClassifier(SHIPPED_KINDS_MODEL)


def test_with_a_material_classifier_each_items_material_is_the_classifiers_reading():
    from wastesort.world.taxonomy import material_of

    rgb, _ = board_photo(2, colour=(40, 90, 200))
    detector = Detector(None, conf=0.05, materials=SHIPPED_MATERIALS_MODEL)
    (found,) = detector.detect([rgb])
    assert found, "nothing found on a plain board with one item"
    mc = detector.materials
    p = mc.probabilities(mc.patches(rgb, [d.box for d in found]))
    for d, pd in zip(found, p):
        assert d.material == MATERIALS[int(np.argmax(pd))]
        if d.material == Material.OTHER:
            assert d.kind == "other"
        else:
            assert material_of(d.kind) == d.material


def wastesort(*args):
    return subprocess.run([sys.executable, "-m", "wastesort.cli", *map(str, args)],
                          capture_output=True, text=True)  # fmt: skip


def test_eval_materials_reports_found_rate_accuracy_and_confusion_and_names_bad_photos(tmp_path):
    photos = photo_folder(tmp_path / "photos", {"plastic": 2, "metal": 1})
    (photos / "metal" / "broken.jpg").write_bytes(b"\xff\xd8 not really")
    out = tmp_path / "eval"
    r = wastesort("eval-materials", "--images", photos, "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("broken.jpg") == 1 and "Traceback" not in r.stderr
    s = json.loads(r.stdout)
    assert s["images"] == 4 and s["unreadable"] == 1
    assert set(s["per_class"]) == {"plastic", "metal"} and s["per_class"]["plastic"]["photos"] == 2
    rows = [json.loads(x) for x in (out / "photos.jsonl").read_text().splitlines()]
    read = [x for x in rows if x["problem"] is None]
    assert s["found_rate"] == round(sum(x["found"] for x in read) / 3, 4)
    right = sum(x["predicted"] == x["material"] for x in read)
    assert s["material_accuracy"] == round(right / 3, 4)
    assert sum(map(sum, s["confusion"]["counts"])) == 3
    assert (out / "confusion.png").stat().st_size > 1000
    assert json.loads((out / "summary.json").read_text()) == s


def test_eval_materials_refuses_an_unknown_class_folder_in_one_line(tmp_path):
    photo_folder(tmp_path / "photos", {"plastik": 1})
    r = wastesort("eval-materials", "--images", tmp_path / "photos")
    assert r.returncode == 2 and "plastik" in r.stderr and r.stderr.count("\n") == 1
    r = wastesort("eval-materials", "--images", tmp_path / "nowhere")
    assert r.returncode == 2 and "nowhere" in r.stderr and r.stderr.count("\n") == 1
