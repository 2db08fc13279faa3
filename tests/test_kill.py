"""`kill -9` at random moments, with real processes and signals, of the two families of commands
that write as they go. `wastesort run --out DIR`: what the run had written stays readable;
events.jsonl parses up to its last whole line, every other file is whole or absent, never half
written (`wastesort.atomic`). `wastesort bench … --out FILE.jsonl`: killed again and again and
run again each time, it ends with every row once, the rows of a run never killed. Each family
gets WASTESORT_KILLS kills (4 in `make test`; docs/RELIABILITY.md gives the count of 20)."""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

KILLS = int(os.environ.get("WASTESORT_KILLS", "4"))
RUN = [sys.executable, "-m", "wastesort.cli", "run", "--station", "conveyor", "--minutes", "0.15",
       "--masks", "truth", "--placement", "place"]  # fmt: skip


def _whole_lines(path: Path) -> list[dict]:
    """The rows of a JSONL file up to its last whole line; a line cut by the kill is left."""
    text = path.read_text()
    return [json.loads(line) for line in text.split("\n")[:-1]]


def _check(out: Path) -> tuple[int, bool]:
    """(events read, whether the run got as far as its summary)."""
    events = _whole_lines(out / "events.jsonl") if (out / "events.jsonl").exists() else []
    done = (out / "summary.json").exists()
    if done:
        json.loads((out / "summary.json").read_text())
    if (out / "lots.jsonl").exists():
        text = (out / "lots.jsonl").read_text()
        assert text.endswith("\n") or text == ""
        [json.loads(line) for line in text.splitlines()]
    for png in out.glob("*.png"):
        if not png.name.startswith("."):  # a dot-file is a write the kill cut short
            assert png.read_bytes().endswith(b"IEND\xaeB`\x82")
    return len(events), done


@pytest.mark.parametrize("kill", range(KILLS))
def test_a_run_killed_at_a_random_moment_leaves_whole_lines_and_whole_files(kill, tmp_path):
    # The moments fall over the run's start, its simulation and its writing (about 11 s here).
    at = random.Random(100 + kill).uniform(1.5, 11.5)
    out = tmp_path / "run"
    p = subprocess.Popen(RUN + ["--seed", str(kill), "--out", str(out)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    time.sleep(at)
    p.send_signal(signal.SIGKILL)
    p.wait()
    _check(out)
    if kill:
        return
    # The same run again, whole, replaces what the killed one left.
    r = subprocess.run(RUN + ["--seed", str(kill), "--out", str(out)], capture_output=True)
    assert r.returncode == 0
    events, done = _check(out)
    assert done and events > 0


BENCH = [sys.executable, "-m", "wastesort.cli", "bench", "grasp", "--trials", "4", "--json"]


def _raw_rows(path: Path) -> list[dict]:
    """The rows as the file holds them, before any reader mends it: whole lines only, each a
    JSON object; a last line the kill cut short is left."""
    if not path.exists():
        return []
    text = path.read_text()
    rows = [json.loads(line) for line in text.split("\n")[:-1] if line.strip()]
    assert all(isinstance(r, dict) for r in rows)
    return rows


def _killed(cmd: list[str], at_s: float) -> None:
    """`cmd` killed with SIGKILL `at_s` into its run, it and every process it started."""
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)  # fmt: skip
    try:
        p.wait(timeout=at_s)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()


def test_a_bench_killed_at_random_moments_and_run_again_keeps_every_row_once(tmp_path):
    from wastesort.tasks import RUN_FIELDS, read_rows

    out = tmp_path / "rows.jsonl"
    cmd = BENCH + ["--out", str(out)]
    rng = random.Random(7)
    # Two workers on every other kill: the kill takes the Dask cluster down with the bench.
    for kill in range(KILLS):
        _killed(cmd + ["--workers", str(1 + kill % 2)], rng.uniform(1.0, 9.0))
        keys = [r["trial"] for r in _raw_rows(out)]
        assert len(keys) == len(set(keys)), keys
    done = subprocess.run(cmd + ["--workers", "2"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    clean = tmp_path / "clean.jsonl"
    subprocess.run(BENCH + ["--out", str(clean), "--workers", "1"], check=True,
                   capture_output=True)  # fmt: skip
    assert [r["trial"] for r in read_rows(out)] == [0, 1, 2, 3]
    assert [r["trial"] for r in _raw_rows(out)] == [0, 1, 2, 3]
    timeless = (*RUN_FIELDS, "plan_ms")
    same = [{k: v for k, v in r.items() if k not in timeless} for r in read_rows(out)]
    assert same == [{k: v for k, v in r.items() if k not in timeless} for r in read_rows(clean)]
