"""Generated layout files, TOML and YAML, most of them wrong (wrong types, numbers out of range or
not finite, unknown keys, empty lists, huge values, bytes that are not text): each either gives a
layout or a ConfigError / WastesortError naming what is wrong, never another exception. Through
the command line a bad one is one line on stderr and exit code 2."""

import dataclasses
import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wastesort.errors import WastesortError
from wastesort.world.config_file import station_layout
from wastesort.world.layouts import LAYOUTS

SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e308, -1e308, 1e-320, 2**63, "", "x" * 10_000]),
    st.text(max_size=20),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: (
        st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)


def _fields(station: str) -> list[str]:
    return [f.name for f in dataclasses.fields(LAYOUTS[station])]


@st.composite
def layout_mappings(draw, station: str) -> dict:
    """Some of the layout's own fields with values of any type, and now and then a key it has
    not got: what a mistyped file holds."""
    names = _fields(station)
    keys = draw(st.lists(st.sampled_from(names), max_size=4, unique=True))
    data = {k: draw(VALUES) for k in keys}
    if draw(st.booleans()):
        data[draw(st.text(min_size=1, max_size=10))] = draw(VALUES)
    return data


def _toml_value(v) -> str:
    """TOML for the values TOML can hold (no null; tables inline); None where it cannot."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v) if abs(v) < 2**63 else None
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        parts = [_toml_value(x) for x in v]
        return None if None in parts else "[" + ", ".join(parts) + "]"
    if isinstance(v, dict):
        parts = [(json.dumps(k), _toml_value(x)) for k, x in v.items()]
        return (
            None
            if any(p is None for _, p in parts)
            else "{" + ", ".join(f"{k} = {p}" for k, p in parts) + "}"
        )
    return None


def _write(tmp_path, data: dict, fmt: str):
    import yaml

    path = tmp_path / f"layout.{fmt}"
    if fmt == "yaml":
        path.write_text(yaml.safe_dump(data, allow_unicode=True))
    else:
        lines = [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in data.items()]
        path.write_text("\n".join(line for line in lines if not line.endswith("= None")) + "\n")
    return path


def _numbers(value):
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    if isinstance(value, list | tuple):
        return [x for v in value for x in _numbers(v)]
    return [value] if isinstance(value, float) else []


def _expect_clean(station: str, path) -> str:
    """'ok' for a layout, else the one-line error; any other exception fails the test."""
    try:
        layout = station_layout(station, path)
        assert all(math.isfinite(x) for x in _numbers(dataclasses.asdict(layout))), layout
        return "ok"
    except WastesortError as e:
        message = str(e)
        assert message and "\n" not in message.strip(), message
        return message


@pytest.mark.parametrize("station", sorted(LAYOUTS))
@pytest.mark.parametrize("fmt", ["toml", "yaml"])
@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_a_generated_layout_file_gives_a_layout_or_one_named_error(station, fmt, data, tmp_path):
    mapping = data.draw(layout_mappings(station))
    _expect_clean(station, _write(tmp_path, mapping, fmt))


@pytest.mark.parametrize("station", sorted(LAYOUTS))
@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(raw=st.binary(max_size=400), suffix=st.sampled_from([".toml", ".yaml", ".yml", ".json"]))
def test_bytes_that_are_not_a_layout_are_one_named_error(station, raw, suffix, tmp_path):
    path = tmp_path / f"layout{suffix}"
    path.write_bytes(raw)
    message = _expect_clean(station, path)
    assert message == "ok" or str(path) in message or "layout" in message or ":" in message


def test_a_bad_layout_through_the_command_line_is_one_line_and_exit_2(tmp_path):
    from typer.testing import CliRunner

    from wastesort.cli import app

    cases = {"belt_speed = -1\n": "belt_speed", "bins = []\n": "bins", "nope = 3\n": "nope",
             "belt_speed = inf\n": "belt_speed", 'items = "many"\n': "items"}  # fmt: skip
    for text, field in cases.items():
        path = tmp_path / "layout.toml"
        path.write_text(text)
        argv = ["render", "--station", "conveyor", "--seed", "1", "--out", str(tmp_path / "out"),
                "--config", str(path)]  # fmt: skip
        r = CliRunner().invoke(app, argv)
        said = [line for line in r.stderr.splitlines() if line.strip()] if r.stderr_bytes else []
        assert r.exit_code == 2, (text, r.output, r.exception)
        assert len(said) == 1 and field in said[0], (text, said)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
