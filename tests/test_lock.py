"""The locks `make run` and `make test` install from: they pin the stack every figure moves with,
each pin with its hashes; they hold every dependency pyproject.toml declares; the environment
these tests run in has the locked versions; and a lock that differs from it is caught."""

import hashlib
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from packaging.requirements import Requirement

from wastesort.errors import ConfigError, WastesortError
from wastesort.lock import (
    DEV_LOCK,
    NO_LOCK,
    RUN_LOCK,
    UNLOCKED,
    installed_lock,
    installed_versions,
    mismatches,
    normalised,
    read_pins,
)
from wastesort.tasks import STACK

REPO = Path(__file__).resolve().parents[1]
LOCKS = [RUN_LOCK, DEV_LOCK]
# Each ships a wheel per platform: the hashes of this machine's alone would tie the lock to it.
BINARY = ("mujoco-core", "numpy", "scipy", "ruckig", "onnxruntime")


def _pinned(path: Path) -> dict[str, str]:
    return {p.name: p.version for p in read_pins(path)}


def _changed_copy(tmp_path: Path, name: str, version: str) -> Path:
    """The run lock with one pin's version changed, its hashes left as they are."""
    text = RUN_LOCK.read_text()
    locked = _pinned(RUN_LOCK)[name]
    changed = tmp_path / "run.lock"
    changed.write_text(text.replace(f"\n{name}=={locked} ", f"\n{name}=={version} ", 1))
    assert _pinned(changed)[name] == version
    return changed


def test_the_locks_sit_where_the_package_reads_them():
    assert RUN_LOCK.parent == REPO / "requirements"
    assert RUN_LOCK.is_file() and DEV_LOCK.is_file()


@pytest.mark.parametrize("lock", LOCKS, ids=lambda p: p.name)
def test_a_lock_pins_the_stack_and_every_pin_has_hashes(lock):
    pins = read_pins(lock)
    names = {p.name for p in pins}
    assert set(STACK) <= names
    assert all(p.hashes for p in pins), [p.name for p in pins if not p.hashes]
    assert all(len(p.hashes) > 3 for p in pins if p.name in BINARY)


def test_every_package_these_tests_run_with_has_its_locked_version():
    for lock in LOCKS:
        assert mismatches(lock) == [], lock
    installed = installed_versions()
    assert all(installed[name] == _pinned(RUN_LOCK)[name] for name in STACK)
    assert installed_lock() == hashlib.sha256(RUN_LOCK.read_bytes()).hexdigest()[:12]


def test_the_run_lock_is_the_dev_lock_less_the_test_tools():
    run, dev = read_pins(RUN_LOCK), read_pins(DEV_LOCK)
    assert set(run) <= set(dev)
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    tools = {normalised(Requirement(r).name) for r in project["optional-dependencies"]["dev"]}
    assert tools <= {p.name for p in dev} - {p.name for p in run}


@pytest.mark.parametrize("lock,extra", [(RUN_LOCK, None), (DEV_LOCK, "dev")],
                         ids=["run", "dev"])  # fmt: skip
def test_a_lock_holds_every_declared_dependency_at_a_version_it_allows(lock, extra):
    """A dependency added to or moved in pyproject.toml without `make lock` is caught here."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    declared = project["dependencies"] + (project["optional-dependencies"][extra] if extra else [])
    pinned = _pinned(lock)
    for line in declared:
        wanted = Requirement(line)
        name = normalised(wanted.name)
        assert name in pinned, f"{lock.name} has no {name}: run `make lock`"
        assert wanted.specifier.contains(pinned[name], prereleases=True), (name, pinned[name])


def test_a_lock_with_one_version_changed_is_caught(tmp_path):
    changed = _changed_copy(tmp_path, "numpy", "0.0.1")
    found = mismatches(changed)
    assert [(m.name, m.locked) for m in found] == [("numpy", "0.0.1")]
    assert found[0].installed == installed_versions()["numpy"]
    assert installed_lock(changed) == UNLOCKED


def test_the_lock_a_row_records_is_the_files_sha256(tmp_path):
    same = tmp_path / "run.lock"
    same.write_text(RUN_LOCK.read_text() + "# the same pins\n")
    assert installed_lock(same) == hashlib.sha256(same.read_bytes()).hexdigest()[:12]
    assert installed_lock(same) != installed_lock(RUN_LOCK)


def test_with_no_lock_shipped_a_row_records_none(tmp_path):
    assert installed_lock(tmp_path / "requirements" / "run.lock") == NO_LOCK


def test_a_pin_for_another_platform_is_not_held_against_this_one(tmp_path):
    lock = tmp_path / "run.lock"
    lock.write_text(f"numpy==0.0.1 ; sys_platform == 'no-such-platform' \\\n"
                    f"    --hash=sha256:{'0' * 64}\n")  # fmt: skip
    assert mismatches(lock) == [] and installed_lock(lock) != UNLOCKED


@pytest.mark.parametrize("line", ["numpy>=2.4", "numpy==2.4.6 ; python_version >> '3'",
                                  "numpy==2.4.6 ; python_version ~= '3'",
                                  "numpy==2.4.6 ; 'a' in 'b'",
                                  "-e .", "--index-url http://127.0.0.1:9/"])  # fmt: skip
def test_a_lock_line_that_is_not_a_pin_names_the_file_and_line(tmp_path, line):
    lock = tmp_path / "run.lock"
    lock.write_text(f"# header\nscipy==1.17.1 \\\n    --hash=sha256:{'0' * 64}\n{line}\n")
    with pytest.raises(ConfigError) as e:
        read_pins(lock)
    assert str(e.value).startswith(f"{lock}: line 4: ") and "\n" not in str(e.value)


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(body=st.binary(max_size=400))
def test_a_lock_of_garbage_is_one_line_naming_it(body, tmp_path):
    lock = tmp_path / "run.lock"
    lock.write_bytes(b"numpy==2.4.6 \\\n" + body)
    try:
        [p.applies_here() for p in read_pins(lock)]
    except WastesortError as e:
        assert str(e).startswith(f"{lock}: ") and "\n" not in str(e), str(e)


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
@pytest.mark.parametrize("stamp,lock", [(".installed", "run.lock"), (".installed-dev", "dev.lock")])
def test_make_installs_every_package_from_its_lock_and_the_package_without_deps(
    tmp_path, stamp, lock
):
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    os.symlink(sys.executable, venv / "bin" / "python")
    plan = subprocess.run(["make", "-n", "-C", str(REPO), f"{venv}/{stamp}", f"VENV={venv}"],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert plan.returncode == 0, plan.stderr
    installs = [ln for ln in plan.stdout.splitlines() if " install " in ln]
    assert len(installs) == 2, plan.stdout
    assert f"--require-hashes -r requirements/{lock}" in installs[0]
    assert "--no-deps -e ." in installs[1]
