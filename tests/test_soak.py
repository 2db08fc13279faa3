"""The soak, `wastesort bench soak`: short episodes one after another in one process, each row
with its crash (if any), invariant violations and the process's resident memory after it, and a
verdict on whether memory stays bounded. Real MuJoCo episodes, kept short (1.2 simulated s: the
belt-speed estimate, no pick) so the soak's own machinery is what is tested."""

import json
import subprocess
import sys

import numpy as np
import pytest

from wastesort.bench.soak import (
    SoakBench,
    failures,
    judge_memory,
    memory_plot_path,
    reference_episode,
    resident_mb,
    run_soak,
)
from wastesort.runs.conveyor import RunConfig
from wastesort.tasks import _malloc_trim, release_memory


def wastesort(*args):
    return subprocess.run([sys.executable, "-m", "wastesort.cli", *args], capture_output=True,
                          text=True)  # fmt: skip


@pytest.fixture(scope="module")
def soak(tmp_path_factory):
    out = tmp_path_factory.mktemp("soak") / "soak.jsonl"
    p = wastesort("bench", "soak", "--episodes", "3", "--minutes", "0.02", "--masks", "truth",
                  "--out", str(out), "--json")  # fmt: skip
    return p, out


def test_a_soak_gives_a_row_per_episode_with_its_memory_and_no_crash(soak):
    p, out = soak
    summary = json.loads(p.stdout)  # one JSON object, and nothing else on stdout
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["episode"] for r in rows] == [0, 1, 2]
    assert [r["seed"] for r in rows] == [7000, 7001, 7002]
    assert not any(r["crashed"] for r in rows)
    assert all(r["rss_mb"] > 0 and r["task_seconds"] > 0 for r in rows)
    assert all(r["invariant_violations"] == 0 for r in rows)
    assert summary["episodes"] == 3 and summary["crashes"] == 0
    assert summary["reference_episode"] == 1
    assert summary["rss_mb_reference"] == rows[0]["rss_mb"]
    assert summary["rss_mb_end"] == rows[-1]["rss_mb"]
    assert memory_plot_path(out).stat().st_size > 0


def test_a_soak_exits_one_with_one_line_exactly_when_it_fails(soak):
    p, _ = soak
    summary = json.loads(p.stdout)
    assert summary["passed"] == (not failures(summary))
    if summary["passed"]:
        assert p.returncode == 0 and p.stderr.strip() == ""
    else:
        assert p.returncode == 1
        assert p.stderr.strip().startswith("wastesort: soak failed: ")
        assert len(p.stderr.strip().splitlines()) == 1


def test_an_episode_that_raises_is_a_crashed_row_and_the_soak_goes_on(tmp_path):
    """A detector file that is not there: the CLI refuses it before a soak, but an episode given
    it raises as it sets up its eyes, after the station is built."""
    out = tmp_path / "soak.jsonl"
    bench = SoakBench(2, 40, RunConfig(minutes=0.02, masks="model"))
    summary = run_soak(bench, out, tmp_path / "missing.onnx")
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["episode"] for r in rows] == [0, 1]
    assert all(r["crashed"] and "missing.onnx" in r["error"] for r in rows)
    assert all(r["rss_mb"] > 0 for r in rows)
    assert summary["crashes"] == 2 and not summary["passed"]
    assert summary["crashed"][1]["seed"] == 41
    assert "2 of 2 episodes crashed" in failures(summary)
    # A soak does not resume: the same soak again runs every episode again.
    done_at_start = []
    run_soak(bench, out, tmp_path / "missing.onnx", progress=done_at_start.append)
    assert done_at_start[0] == 0
    assert len(out.read_text().splitlines()) == 2


@pytest.mark.skipif(_malloc_trim() is None, reason="a C library without malloc_trim")
def test_memory_freed_in_small_pieces_stays_resident_until_it_is_released():
    """What piled up over a soak's episodes (docs/RELIABILITY.md, soak): pieces below malloc's
    mmap threshold, most freed but some kept among them, so no free top of the heap to give
    back on its own."""
    pieces = [np.ones(8192) for _ in range(4000)]  # 64 KB each, 256 MB
    kept = pieces[9::10]
    del pieces
    before = resident_mb()
    release_memory()
    assert before - resident_mb() > 150
    assert len(kept) == 400


def test_the_reference_episode_is_the_20th_or_half_way_into_a_short_soak():
    assert [reference_episode(n) for n in (1, 3, 4, 10, 39, 40, 200, 1000)] == [1, 1, 2, 5, 19,
                                                                                20, 20, 20]


def test_memory_that_grows_an_mb_an_episode_is_a_leak_and_noise_over_a_warm_up_is_not():
    rng = np.random.default_rng(0)
    episodes = np.arange(200)
    leak = judge_memory(600 + 1.0 * episodes)
    assert not leak.bounded and leak.growth_ratio == pytest.approx(799 / 619, abs=1e-4)
    assert leak.slope_mb_per_episode == pytest.approx(1.0)
    # The first episodes load what stays loaded, then memory only wobbles.
    warm = np.minimum(500 + 10.0 * episodes, 650) + rng.normal(0, 3, 200)
    flat = judge_memory(warm)
    assert flat.bounded and flat.reference_episode == 20
    assert abs(flat.slope_mb_per_episode) < 0.1
    assert judge_memory([640.0]).bounded and judge_memory([640.0]).slope_mb_per_episode is None
    assert not judge_memory([600.0, 661.0]).bounded and judge_memory([600.0, 659.0]).bounded


def test_each_reason_to_fail_is_one_phrase():
    ok = {"memory_bounded": True, "rss_growth_ratio": 1.01, "reference_episode": 20,
          "max_growth": 0.1, "crashes": 0, "episodes": 200, "invariant_violations": 0,
          "invariants": {"books": 0, "joint_speed": 0}}  # fmt: skip
    assert failures(ok) == []
    bad = ok | {"memory_bounded": False, "rss_growth_ratio": 1.25, "crashes": 3,
                "invariant_violations": 7, "invariants": {"books": 0, "joint_speed": 7}}
    assert failures(bad) == [
        "resident memory grew 1.250× from episode 20 to the last (bound 1.10×)",
        "3 of 200 episodes crashed",
        "7 invariant violations (joint_speed)",
    ]


@pytest.mark.parametrize(
    "args,option",
    [
        (["--episodes", "0"], "episodes"),
        (["--station", "attic"], "station"),
        (["--minutes", "0"], "minutes"),
        (["--minutes", "-1"], "minutes"),
        (["--placement", "juggle"], "placement"),
    ],
)
def test_bad_soak_settings_get_one_line_naming_the_option(args, option, tmp_path):
    p = wastesort("bench", "soak", "--out", str(tmp_path / "soak.jsonl"), *args)
    assert p.returncode == 2, p.stderr
    assert option in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "soak.jsonl").exists()
