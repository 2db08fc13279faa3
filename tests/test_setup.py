"""The Makefile's robot step, run as `make robots` with the interpreter running these tests.

Both ways the README's two commands can meet a machine: with an offline Menagerie copy
(MENAGERIE_ROOT) nothing is fetched; with neither that nor the shared copy, the missing robots are
fetched into the package's cache. The fetch is pointed at a closed loopback port, so it fails here
as it would offline, and must say so in one line.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from wastesort.world.robot_cache import STATION_ROBOTS

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "menagerie"
CLOSED_PORT = "http://127.0.0.1:9"  # discard port, nothing listens: refused at once


def _make_robots(tmp_path: Path, **env: str) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k != "MENAGERIE_ROOT"}
    base.update(MENAGERIE_CACHE_DIR=str(tmp_path / "cache"), MENAGERIE_BASE_URL=CLOSED_PORT)
    base.update(env)
    bin_dir = Path(sys.executable).parent
    return subprocess.run(
        ["make", "-s", "-C", str(REPO), "robots", f"BIN={bin_dir}"],
        env=base, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def _cached_files(tmp_path: Path) -> list[Path]:
    cache = tmp_path / "cache"
    return [p for p in cache.rglob("*") if p.is_file()] if cache.exists() else []


pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")


@pytest.mark.skipif(not SHARED.is_dir(), reason="needs an offline Menagerie copy")
def test_with_menagerie_root_set_the_robot_step_fetches_nothing(tmp_path):
    done = _make_robots(tmp_path, MENAGERIE_ROOT=str(SHARED))
    assert done.returncode == 0, done.stderr
    assert "none fetched" in done.stdout and str(SHARED) in done.stdout
    assert "fetching" not in done.stdout
    assert _cached_files(tmp_path) == []


@pytest.mark.skipif(not SHARED.is_dir(), reason="needs an offline Menagerie copy")
def test_the_shared_copy_is_taken_as_menagerie_root_when_it_is_unset(tmp_path):
    done = _make_robots(tmp_path, SHARED_MENAGERIE=str(SHARED))
    assert done.returncode == 0, done.stderr
    assert f"MENAGERIE_ROOT={SHARED}" in done.stdout
    assert _cached_files(tmp_path) == []


def test_a_menagerie_root_without_a_station_robot_is_refused_by_name(tmp_path):
    partial = tmp_path / "partial"
    for name in STATION_ROBOTS[1:]:
        (partial / name).mkdir(parents=True)
    done = _make_robots(tmp_path, MENAGERIE_ROOT=str(partial))
    assert done.returncode != 0
    line = done.stderr.strip().splitlines()[0]
    assert line.startswith("wastesort: ") and f"no {STATION_ROBOTS[0]}/" in line


def test_with_neither_the_robot_step_fetches_into_the_cache_and_fails_offline_in_one_line(
    tmp_path,
):
    done = _make_robots(tmp_path, SHARED_MENAGERIE=str(tmp_path / "absent"))
    assert done.returncode != 0
    said = done.stdout.strip().splitlines()
    assert said and said[0].startswith("fetching robot models " + STATION_ROBOTS[0])
    assert str(tmp_path / "cache") in said[0]
    errors = [ln for ln in done.stderr.splitlines() if ln.startswith("wastesort: ")]
    assert len(errors) == 1
    assert f"could not fetch robot model {STATION_ROBOTS[0]!r}" in errors[0]
    assert "127.0.0.1:9" in errors[0] and "MENAGERIE_ROOT" in errors[0]
    assert not any((tmp_path / "cache" / "models").glob("*"))


def test_robots_already_in_the_cache_are_not_fetched_again(tmp_path):
    import mujoco_menagerie

    cache = mujoco_menagerie.Cache(dir=tmp_path / "cache")
    for name in STATION_ROBOTS[1:]:
        published = cache.model_path(mujoco_menagerie.get(name))
        published.mkdir(parents=True)
        (published / ".complete").write_text("{}")
    done = _make_robots(tmp_path, SHARED_MENAGERIE=str(tmp_path / "absent"))
    assert done.returncode != 0
    said = done.stdout.strip().splitlines()
    assert said == [f"fetching robot models {STATION_ROBOTS[0]} into {tmp_path / 'cache'} (once)"]

    published = cache.model_path(mujoco_menagerie.get(STATION_ROBOTS[0]))
    published.mkdir(parents=True)
    (published / ".complete").write_text("{}")
    done = _make_robots(tmp_path, SHARED_MENAGERIE=str(tmp_path / "absent"))
    assert done.returncode == 0, done.stderr
    said = f"robot models: 4 already in the cache {tmp_path / 'cache'}, none fetched"
    assert done.stdout.strip() == said
