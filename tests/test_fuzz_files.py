"""Corrupt files where the commands read them: clouds of garbage bytes, cut ONNX models, scorer
and residual tables that are not, results files cut or mangled. Each is a one-line
WastesortError naming the file (exit code 2 through the command line), never a traceback."""

import json
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wastesort.errors import WastesortError

FIXTURES = [HealthCheck.function_scoped_fixture]
PCD_HEAD = (b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 100\n"
            b"HEIGHT 1\nPOINTS 100\n")  # fmt: skip


def _one_line_or_ok(load, path):
    try:
        load(path)
    except WastesortError as e:
        assert str(path) in str(e) and "\n" not in str(e), str(e)


@settings(max_examples=200, deadline=None, suppress_health_check=FIXTURES)
@given(
    head=st.sampled_from([b"", PCD_HEAD + b"DATA ascii\n", PCD_HEAD + b"DATA binary\n",
                          PCD_HEAD + b"DATA binary_compressed\n", b"ply\nformat ascii 1.0\n",
                          b"\x93NUMPY\x01\x00"]),  # fmt: skip
    body=st.binary(max_size=600),
    suffix=st.sampled_from([".pcd", ".ply", ".npy"]),
)
def test_a_cloud_file_of_garbage_is_one_line_naming_it(head, body, suffix, tmp_path):
    from wastesort.sense.cloud_files import load_cloud, load_pcd_fields

    path = tmp_path / f"cloud{suffix}"
    path.write_bytes(head + body)
    _one_line_or_ok(load_cloud, path)
    if suffix == ".pcd":
        _one_line_or_ok(load_pcd_fields, path)


@settings(max_examples=12, deadline=None, suppress_health_check=FIXTURES)
@given(share=st.floats(0.0, 0.999))
def test_a_cut_onnx_model_is_one_line_naming_it(share, tmp_path):
    from wastesort.perceive.detector import SHIPPED_KINDS_MODEL
    from wastesort.perceive.onnx_model import open_session

    path = tmp_path / "model.onnx"
    data = SHIPPED_KINDS_MODEL.read_bytes()
    path.write_bytes(data[: int(share * len(data))])
    _one_line_or_ok(lambda p: open_session(p, 1), path)


TABLES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=6),
    lambda inner: st.lists(inner, max_size=9) | st.dictionaries(st.text(max_size=9), inner,
                                                                  max_size=4),  # fmt: skip
    max_leaves=14,
)


@settings(max_examples=200, deadline=None, suppress_health_check=FIXTURES)
@given(body=TABLES, raw=st.binary(max_size=40), as_json=st.booleans())
def test_a_scorer_or_residual_table_that_is_not_one_is_one_line(body, raw, as_json, tmp_path):
    from wastesort.grasp.scorer import FEATURES, load_weights
    from wastesort.toss.residual import load_residual

    if isinstance(body, dict) and as_json:
        body = {"features": list(FEATURES), "weights": body.get("", [0.1] * 9),
                "ratios": body} | body  # fmt: skip
    path = tmp_path / "table.json"
    path.write_bytes(json.dumps(body).encode() if as_json else raw)
    for load in (load_weights.__wrapped__, load_residual.__wrapped__):
        _one_line_or_ok(load, path)


def test_the_shipped_tables_still_load():
    from wastesort.grasp.scorer import DEFAULT_SCORER, FEATURES, load_weights
    from wastesort.toss.residual import DEFAULT_RESIDUAL, load_residual

    assert load_weights.__wrapped__(DEFAULT_SCORER).shape == (len(FEATURES),)
    assert load_residual.__wrapped__(DEFAULT_RESIDUAL).ratios


@pytest.mark.parametrize(
    "tail, problem",
    [(b'{"trial": 3, "ok": tr', None), (b"\xff\xfe\n", "line 3 is not JSON"),
     (b"[1, 2]\n", "line 3 is not a row"), (b"nul\n", "line 3 is not JSON")],
)  # fmt: skip
def test_a_results_file_cut_or_mangled_at_its_end(tail, problem, tmp_path):
    from wastesort.tasks import read_rows

    out = tmp_path / "rows.jsonl"
    out.write_bytes(b'{"trial": 1}\n{"trial": 2}\n' + tail)
    if problem is None:  # cut in the middle of its last line: that line is dropped, not an error
        assert [r["trial"] for r in read_rows(out)] == [1, 2]
        assert out.read_bytes().endswith(b"}\n")
        return
    with pytest.raises(WastesortError, match=problem):
        read_rows(out)


def test_a_cut_model_through_the_command_line_is_one_line_and_exit_2(tmp_path):
    import subprocess
    import sys

    from wastesort.perceive.detector import SHIPPED_KINDS_MODEL

    cut = tmp_path / "kinds.onnx"
    shutil.copy(SHIPPED_KINDS_MODEL, cut)
    cut.write_bytes(cut.read_bytes()[:5000])
    image = tmp_path / "photo.png"
    import imageio.v3 as iio

    iio.imwrite(image, np.zeros((64, 64, 3), np.uint8))
    r = subprocess.run([sys.executable, "-m", "wastesort.cli", "detect", str(image), "--kinds",
                        str(cut)], capture_output=True, text=True)  # fmt: skip
    said = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2 and len(said) == 1 and "kinds.onnx" in said[0], r.stderr
