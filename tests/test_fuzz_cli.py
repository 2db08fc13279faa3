"""Generated command lines for every command, each with at least one thing wrong in it: a value of
the wrong type, a number out of range or not finite, a choice that is not one, a file that is
missing, not a file or garbage, an output under a regular file, an option the command has not
got, a stray argument. Every one must end with exit code 2 and exactly one line on stderr that
names the option or file it was given wrong, never a traceback and never a run. They go in
process through `wastesort.cli.main`, the installed entry point, 200 per command."""

from __future__ import annotations

import contextlib
import io
import os
import signal
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import typer
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wastesort.cli import app, main

OUTPUTS = {"out", "video"}  # Path options a command writes; every other Path is read
NEVER_WRONG = {"vlm_model", "help"}  # any text is a model name
ONE_OF_NEEDED = {(("train-materials",), "renders")}  # photos or renders: given as if required
SECONDS_PER_LINE = 30  # a line that runs this long was taken as good: a failure
LINES = int(os.environ.get("WASTESORT_FUZZ_LINES", "200"))  # per command


def _commands(group, prefix=()) -> list[tuple[tuple[str, ...], object]]:
    found = []
    for name, sub in group.commands.items():
        if hasattr(sub, "commands"):
            found += _commands(sub, (*prefix, name))
        else:
            found.append(((*prefix, name), sub))
    return found


COMMANDS = dict(_commands(typer.main.get_command(app)))


@dataclass(frozen=True)
class Files:
    """Things on disk a wrong value points at, and good ones for required inputs."""

    root: Path
    garbage: Path  # bytes that are no format's, nor UTF-8
    empty_dir: Path
    photo: Path
    cloud: Path

    def missing(self, name: str) -> str:
        return str(self.root / "no-such" / name)

    def under_a_file(self, name: str) -> str:
        return str(self.garbage / name)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """In a folder of their own, which is also where the commands run: a line taken as good
    writes its default outputs there, not into the checkout."""
    import imageio.v3 as iio

    root = tmp_path_factory.mktemp("fuzz_cli")
    here = os.getcwd()
    os.chdir(root)
    garbage = root / "garbage.bin"
    garbage.write_bytes(b"\xff\xfe\x00\x81" + bytes(range(256)) * 4)
    (root / "empty").mkdir()
    iio.imwrite(root / "photo.png", np.full((48, 64, 3), 200, np.uint8))
    np.save(root / "cloud.npy", np.random.default_rng(0).uniform(-0.05, 0.05, (500, 3)))
    yield Files(root, garbage, root / "empty", root / "photo.png", root / "cloud.npy")
    os.chdir(here)


def _kind(param) -> str:
    """int | float | bool | path | str, from the option's annotation (lists by their items)."""
    text = str(param.type_descriptor.annotation)
    for kind in ("bool", "int", "float", "Path"):
        if kind in text:
            return kind.lower()
    return "str"


INTS = st.sampled_from(["abc", "", "1.5", "nan", "-1", "-7", str(2**63), str(10**30), "1e3"])
FLOATS = st.sampled_from(["abc", "", "nan", "inf", "-inf", "-1", "-0.5", "1e309", "1e300", "4e20"])
WORDS = st.text(
    st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=8
)
SPECIAL = {
    "scheduler": st.sampled_from(["", "zzz", "tcp://", "tcp://host:port", "udp://1.2.3.4:1"]),
    "vlm_base_url": st.sampled_from(["", "zzz", "ftp://example", "http//x"]),
    "fault": st.sampled_from([
        "zzz", "camera_dropout", "camera_dropout=", "camera_dropout=nan", "camera_dropout=-1",
        "camera_dropout=2", "=0.1", "mislabel=abc", "heavy=inf",
    ]),
    "split": st.sampled_from(["x", "train=", "zzz=photo.png", "train=no-such.txt"]),
}


# `bench faults --fault` takes a fault's name, not NAME=RATE.
FAULT_NAMES = st.sampled_from(["zzz", "", "camera_dropout=0.1", "base_push", "vlm_timeout"])


def _wrong_value(draw, param, files: Files, path: tuple[str, ...]) -> str:
    if path == ("bench", "faults") and param.name == "fault":
        return draw(FAULT_NAMES)
    if param.name in SPECIAL:
        return draw(SPECIAL[param.name])
    kind = _kind(param)
    if kind == "int":
        return draw(INTS)
    if kind == "float":
        return draw(FLOATS)
    if kind == "path" and param.name in OUTPUTS:
        return files.under_a_file(draw(st.sampled_from(["out", "x.json", "x.onnx", "v.mp4"])))
    if kind == "path" or param.name in ("kinds", "materials"):
        return draw(st.sampled_from(
            [files.missing("x.toml"), str(files.garbage), str(files.empty_dir)]
        ))  # fmt: skip
    return draw(WORDS.filter(lambda w: w.strip() not in _good_choices(param)))


def _good_choices(param) -> set[str]:
    """Words that may be right for a str option: its default, and those its help lists."""
    words = {str(param.default)} if param.default is not None else set()
    for token in (param.help or "").replace(",", " ").replace("|", " ").split():
        words.add(token.strip("()'.:;"))
    return words


def _good_required(param, files: Files, n: int) -> list[str]:
    """A plausible value for a required option or argument the line gets right."""
    if param.name in OUTPUTS:
        return [str(files.root / f"new-{n}")]
    if param.name == "images" and _kind(param) == "path" and param.param_type_name == "argument":
        return [str(files.photo)]
    if param.name == "cloud":
        return [str(files.cloud)]
    if _kind(param) == "int":
        return ["3"]
    return [str(files.empty_dir)]


@st.composite
def wrong_lines(draw, path: tuple[str, ...], files: Files) -> tuple[list[str], list[str]]:
    """(argv, names any of which the error may name)."""
    command = COMMANDS[path]
    options = [p for p in command.params if p.param_type_name == "option"]
    wrongable = [p for p in options if p.name not in NEVER_WRONG]
    argv, names, wronged = [*path], [], set()
    for _ in range(draw(st.integers(1, 3))):
        how = draw(st.sampled_from(["value"] * 6 + ["unknown", "stray", "flag"]))
        flags = [p for p in wrongable if _kind(p) == "bool"]
        values = [p for p in wrongable if _kind(p) != "bool"]
        if how == "value" and values:
            p = draw(st.sampled_from(values))
            value = _wrong_value(draw, p, files, path)
            argv += [p.opts[0], value]
            names += [p.opts[0], p.name, value]
            wronged.add(p.name)
        elif how == "flag" and flags:
            p = draw(st.sampled_from(flags))
            argv.append(f"{p.opts[0]}={draw(st.sampled_from(['1', 'yes', '']))}")
            names.append(p.opts[0])
        elif how == "stray" and not any(p.param_type_name == "argument" for p in command.params):
            words = draw(st.sampled_from([["extra"], ["42"], ["-"], ["--", "extra"]]))
            argv += words
            names.append(words[-1])
        else:
            option = "--" + draw(st.sampled_from(["bogus", "minute", "seeds", "out-dir", "x"]))
            argv.append(option)
            names.append(option)
    for n, p in enumerate(command.params):
        if (p.required or (path, p.name) in ONE_OF_NEEDED) and p.name not in wronged:
            good = _good_required(p, files, n)
            argv += good if p.param_type_name == "argument" else [p.opts[0], *good]
            names += [*p.opts, p.name, *good]
    return argv, names


def _alarm(signum, frame):
    raise TimeoutError(f"ran over {SECONDS_PER_LINE} s: a wrong line was taken as good")


def run_main(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(SECONDS_PER_LINE)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main(argv)
                code = 0
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else 1
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return code, out.getvalue(), err.getvalue()


def _names_one(line: str, names: list[str]) -> bool:
    forms = set()
    for n in names:
        forms |= {n, n.replace("_", "-"), n.replace("-", "_").lstrip("_")}
    return any(f and f in line for f in forms)


@pytest.mark.parametrize("path", sorted(COMMANDS), ids=" ".join)
@settings(max_examples=LINES, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_every_wrong_command_line_is_one_line_and_exit_2(path, files, data):
    argv, names = data.draw(wrong_lines(path, files))
    code, _, err = run_main(argv)
    lines = err.strip().splitlines()
    assert code == 2, (argv, code, err[-2000:])
    assert len(lines) == 1, (argv, err[-2000:])
    assert lines[0].startswith("wastesort: "), (argv, lines)
    assert _names_one(lines[0], names), (argv, lines[0])


def test_the_entry_point_is_main():
    from importlib.metadata import entry_points

    (point,) = [e for e in entry_points(group="console_scripts") if e.name == "wastesort"]
    assert point.value == "wastesort.cli:main"
