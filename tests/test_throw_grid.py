"""DrakeSort's Table I on the iiwa: the grid's world, the hand-over, a throw at the target
DrakeSort failed (left at 0.5 m), the keyframe columns beside the paper's, and the command."""

import json
import subprocess
import sys

import numpy as np
import pytest

from wastesort import stations
from wastesort.bench.throw_grid import (
    STAND_INS,
    ThrowGridBench,
    grid_layout,
    hand_over,
    run,
    trial,
)
from wastesort.skills.keyframe_throw import keyframes_for, throw_start
from wastesort.skills.throw import bin_target
from wastesort.toss.keyframes import TABLE_I, TARGET_Z_M, plan_keyframes
from wastesort.toss.residual import TossResidual

LEFT_HALF_M = 0  # Table I's row: left, 0.5 m


@pytest.mark.parametrize("kind", STAND_INS)
def test_the_bin_stands_at_the_target_and_the_hand_holds_each_stand_in(kind):
    row = TABLE_I[7]  # right, 2 m
    st = stations.build("pedestals", grid_layout(kind, row.x, row.y), 0)
    target = bin_target(st, st.scene.bins[1])
    p_from_base = target.p_W - st.drive.p_W_base
    np.testing.assert_allclose(p_from_base, [row.x, row.y, TARGET_Z_M], atol=1e-6)
    assert hand_over(st, 0, 20.0)
    # Held at the TCP by the pads' reading, not lying on the floor.
    assert np.linalg.norm(st.scene.p_W(0) - st.drive.state.X_WG(st.scene.data)[:3, 3]) < 0.08


def test_an_arc_throw_lands_left_at_half_a_metre_where_drakesort_failed():
    row = trial(ThrowGridBench("arc", residual=False), LEFT_HALF_M, 0, TossResidual())
    assert row["thrown"] and row["s1"] and row["s2"], row
    assert row["landing_error_m"] < 0.15 and row["ratio"] > 0.5


def test_the_keyframe_columns_are_eq_2_to_4_from_the_stations_throw_start():
    for cell in (0, 11, 15):
        row = TABLE_I[cell]
        st = stations.build("pedestals", grid_layout(STAND_INS[0], row.x, row.y), 0)
        k = keyframes_for(st, bin_target(st, st.scene.bins[1]))
        p_S = throw_start(st)
        assert p_S[1] == pytest.approx(st.drive.p_W_base[1])  # throw_start at y = 0
        ref = plan_keyframes(p_S, st.drive.p_W_base + [row.x, row.y, TARGET_Z_M])
        assert k.d_throw_m == pytest.approx(ref.d_throw_m, abs=1e-6)
        assert k.v_throw == pytest.approx(ref.v_throw, rel=1e-6)


def test_a_grid_of_one_target_gives_its_cell_and_the_totals():
    got = run(ThrowGridBench("keyframes", trials=1, targets=(11,)))
    assert got["targets"] == 1 and got["trials"] == 1 and len(got["cells"]) == 1
    cell = got["cells"][0]
    assert (cell["direction"], cell["x"], cell["y"]) == ("forward", 2.0, 0.0)
    assert {"s1", "s2", "landing_error_m_median", "opt_dist", "v_throw", "paper"} <= set(cell)
    assert cell["paper"]["opt_dist"] == TABLE_I[11].opt_dist
    # A keyframed throw that ran counts its S1; one that could not run, its reason.
    assert cell["thrown"] == 1 or cell["not_thrown"]
    assert got["s2"] <= got["s1"] <= 1.0


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "wastesort.cli", "bench", "throw-grid", *args],
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.mark.parametrize(
    "args,field",
    [(["--throw", "sling"], "throw"), (["--kind", "rock"], "kind"),
     (["--trials", "0"], "trials"), (["--target", "20"], "target")],  # fmt: skip
)
def test_bad_throw_grid_options_are_one_line_naming_the_field(args, field):
    r = _cli(*args, "--json")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and r.stdout == ""


def test_the_command_prints_one_json_object_and_writes_the_figure(tmp_path):
    r = _cli("--target", "0", "--trials", "1", "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["throw"] == "arc" and got["cells"][0]["trials"] == 1
    assert (tmp_path / "throw_grid.png").stat().st_size > 10_000
    rows = (tmp_path / "throw_grid.jsonl").read_text().splitlines()
    assert len(rows) == 1 and json.loads(rows[0])["direction"] == "left"


def test_a_target_beyond_the_iiwas_joint_speeds_says_how_far_short_it_falls():
    row = trial(ThrowGridBench("arc"), 15, 0, TossResidual())  # left-forward, 2.83 m away
    assert not row["thrown"]
    assert row["reason"].startswith("beyond the joint speed limits")
    share = float(row["reason"].rsplit("at most ", 1)[1].split()[0])
    assert 0.3 < share < 1.0
