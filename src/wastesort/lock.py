"""The locks of exact versions that `make run` and `make test` install from, read back against
the running environment.

`requirements/run.lock` pins every package the runtime needs and `requirements/dev.lock` those
and the test tools, each pin with the sha256 of every file the index has for that version, so
the locks hold on any platform (`make lock` writes both). A row records `installed_lock()`
beside the package versions: the first 12 hex of the run lock's sha256 when every package it
pins for this platform that is installed here has its locked version, `unlocked` when one
differs, `none` where no lock ships (an install from a wheel has no `requirements/`).
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from importlib.metadata import distributions
from pathlib import Path

from packaging.markers import InvalidMarker, Marker, UndefinedComparison, UndefinedEnvironmentName

from wastesort.errors import ConfigError
from wastesort.text_files import read_text

# In a checkout (and an editable install) this file is src/wastesort/lock.py.
REQUIREMENTS = Path(__file__).resolve().parents[2] / "requirements"
RUN_LOCK = REQUIREMENTS / "run.lock"
DEV_LOCK = REQUIREMENTS / "dev.lock"

NO_LOCK = "none"
UNLOCKED = "unlocked"

_PIN = re.compile(r"(?P<name>[A-Za-z0-9][A-Za-z0-9._-]*)(?:\[[^\]]*\])?==(?P<version>[^\s;]+)"
                  r"\s*(?:;\s*(?P<marker>.+?))?")  # fmt: skip
_HASH = re.compile(r"--hash=(?P<hash>sha256:[0-9a-f]{64})")


@dataclass(frozen=True)
class Pin:
    """One `name==version` line of a lock; `name` is normalised (PEP 503)."""

    name: str
    version: str
    marker: str | None  # the environments the pin is for; None: all
    hashes: tuple[str, ...]  # sha256:HEX, one per file of the version

    def applies_here(self) -> bool:
        return self.marker is None or Marker(self.marker).evaluate()


@dataclass(frozen=True)
class Mismatch:
    name: str
    locked: str
    installed: str


def normalised(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _logical_lines(text: str):
    """(line number, text) of each requirement, its `\\`-continued lines joined, comments out."""
    joined, start = "", 0
    for number, line in enumerate(text.splitlines(), 1):
        line = re.sub(r"(^|\s)#.*", "", line).rstrip()
        if not joined:
            start = number
        if line.endswith("\\"):
            joined += line[:-1] + " "
            continue
        joined += line
        if joined.strip():
            yield start, joined.strip()
        joined = ""
    if joined.strip():
        yield start, joined.strip()


def read_pins(path: Path) -> tuple[Pin, ...]:
    """Every pin of the lock at `path`; a line that is not `name==version [; marker]` with its
    hashes is a ConfigError naming the file and line."""
    text = read_text(path, "lock")
    pins = []
    for number, line in _logical_lines(text):
        head = _HASH.sub("", line).strip()
        found = _PIN.fullmatch(head)
        if found is None:
            raise ConfigError(f"line {number}", f"not name==version with its hashes: {head!r}",
                              str(path))  # fmt: skip
        marker = found["marker"]
        if marker is not None:
            # Evaluated once here, so that one that parses but cannot be evaluated (`'a' in 'b'`)
            # is a bad line too.
            try:
                Marker(marker).evaluate()
            except (InvalidMarker, UndefinedComparison, UndefinedEnvironmentName):
                raise ConfigError(f"line {number}", f"bad marker {marker!r}", str(path)) from None
        pins.append(Pin(normalised(found["name"]), found["version"], marker,
                        tuple(h["hash"] for h in _HASH.finditer(line))))  # fmt: skip
    return tuple(pins)


def installed_versions() -> dict[str, str]:
    """Each installed distribution's version; of two with one name, the first on the path, the
    one `import` finds."""
    found: dict[str, str] = {}
    for d in distributions():
        if d.metadata["Name"]:
            found.setdefault(normalised(d.metadata["Name"]), d.version)
    return found


def mismatches(path: Path = RUN_LOCK) -> list[Mismatch]:
    """The packages the lock pins for this platform that are installed here at another version."""
    installed = installed_versions()
    here = [p for p in read_pins(path) if p.applies_here() and p.name in installed]
    return [Mismatch(p.name, p.version, installed[p.name]) for p in here
            if installed[p.name] != p.version]  # fmt: skip


def installed_lock(path: Path = RUN_LOCK) -> str:
    """The lock this environment was installed from, as a row records it (module docstring)."""
    if not Path(path).is_file():
        return NO_LOCK
    if mismatches(path):
        return UNLOCKED
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]
