"""`kill -9` at random moments of `wastesort run --out DIR`, with real processes and signals:
what the run had written stays readable. events.jsonl parses up to its last whole line; every
other file is whole or absent, never half written (`wastesort.atomic`)."""

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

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


@pytest.mark.parametrize("kill", range(4))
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
