"""The command line as a user meets it: real subprocesses, real exit codes."""

import json
import subprocess
import sys

import imageio.v3 as iio
import numpy as np


def wastesort(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "wastesort.cli", *args], capture_output=True, text=True, cwd=cwd
    )


def test_help_lists_commands():
    r = wastesort("--help")
    assert r.returncode == 0
    assert "render" in r.stdout and "bench" in r.stdout


def test_unknown_station_is_one_line_exit_2(tmp_path):
    r = wastesort("render", "--station", "moon", "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0
    assert "station" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


def test_bad_config_value_keeps_earlier_output(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("earlier result")
    cfg = tmp_path / "c.toml"
    cfg.write_text("belt_speed = -1.0\n")
    r = wastesort("render", "--config", str(cfg), "--out", str(out))
    assert r.returncode == 2
    assert r.stderr.startswith(f"wastesort: {cfg}: belt_speed:")  # the file and its field
    assert (out / "keep.txt").read_text() == "earlier result"


def test_render_writes_pngs_and_ground_truth(tmp_path):
    cfg = tmp_path / "small.toml"
    cfg.write_text("items = 4\nitems_on_belt = 3\n[camera]\nwidth = 160\nheight = 120\n")
    out = tmp_path / "r"
    r = wastesort(
        "render", "--station", "conveyor", "--seed", "3", "--config", str(cfg), "--out", str(out)
    )
    assert r.returncode == 0, r.stderr
    scene = json.loads((out / "scene.json").read_text())
    assert scene["station"] == "conveyor" and len(scene["items"]) == 4
    pngs = ("rgb", "depth", "seg")
    for cam in scene["cameras"]:
        assert (cam["width"], cam["height"]) == (160, 120)  # the config file's camera size
        rgb, depth, seg = (iio.imread(out / cam["name"] / f"{n}.png") for n in pngs)
        assert rgb.shape == depth.shape == seg.shape == (120, 160, 3)
        colours = len(np.unique(seg.reshape(-1, 3), axis=0))
        assert 2 <= colours <= 1 + len(scene["items"])  # the background and the items in view
    item = scene["items"][0]
    assert set(item) >= {"id", "kind", "material", "bin", "p_W", "quat_W"}


PERCEPTION_KEYS = {
    "trials",
    "objects",
    "centroid_error_m_median",
    "centroid_error_m_p95",
    "material_accuracy_single_view",
    "material_accuracy_fused",
    "latency_ms_median",
}


def test_bench_perception_prints_one_json_object_with_its_keys():
    r = wastesort("bench", "perception", "--trials", "1", "--masks", "truth", "--json")
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result.keys() >= PERCEPTION_KEYS
    assert result["objects"] == 3 and result["centroid_error_m_median"] < 0.02


def test_bench_perception_bad_classifier_or_model_is_one_line_exit_2(tmp_path):
    r = wastesort("bench", "perception", "--classifier", "crystal-ball", "--masks", "truth")
    assert r.returncode == 2 and r.stderr.startswith("wastesort: classifier:")
    r = wastesort("bench", "perception", "--model", str(tmp_path / "none.onnx"))
    assert r.returncode == 2 and "none.onnx" in r.stderr and r.stderr.count("\n") == 1


def test_bench_perception_goes_on_when_the_vlm_endpoint_is_down():
    r = wastesort(
        "bench", "perception", "--trials", "1", "--masks", "truth", "--classifier", "vlm",
        "--vlm-base-url", "http://127.0.0.1:9/v1", "--json",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    vlm, n = result["vlm"], result["vlm"]["requests"]
    assert n > 0 and vlm["fallbacks"] == n and vlm["answered"] == vlm["cached"] == 0
    assert vlm["failures"] == {"APIConnectionError": n}  # every request failed, and why
    note = f"vlm: {n} labels fell back to the detector's (APIConnectionError ×{n})"
    assert note in result["notes"]
