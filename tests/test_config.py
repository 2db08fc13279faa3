from pathlib import Path

import pytest

from wastesort.errors import ConfigError, WastesortError
from wastesort.world.config_file import station_layout
from wastesort.world.layouts import ConveyorLayout, FloorLayout, PedestalsLayout


@pytest.mark.parametrize("cls", [ConveyorLayout, PedestalsLayout, FloorLayout])
def test_defaults_are_valid(cls):
    cls().validate()


@pytest.mark.parametrize(
    ("station", "override", "field"),
    [
        ("conveyor", {"belt_speed": -0.1}, "belt_speed"),
        ("conveyor", {"items": 0}, "items"),
        ("conveyor", {"kinds": ["banana"]}, "kinds"),
        ("conveyor", {"feed_rate": float("nan")}, "feed_rate"),
        ("floor", {"items": 0}, "items"),
        ("floor", {"room_size": 4.0}, "room_size"),
        ("floor", {"floor_texture": "lava"}, "floor_texture"),
        ("pedestals", {"kinds": []}, "kinds"),
    ],
)
def test_bad_values_name_their_field(station, override, field):
    with pytest.raises(ConfigError) as e:
        station_layout(station, **override)
    assert e.value.field == field
    assert str(e.value).startswith(field + ":")


def test_unknown_station():
    with pytest.raises(ConfigError, match="station"):
        station_layout("moon")


def test_toml_file_overrides_defaults(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(
        'belt_speed = 0.35\nkinds = ["drink_can", "glass_bottle"]\n[camera]\nwidth = 320\n'
    )
    layout = station_layout("conveyor", p)
    assert layout.belt_speed == 0.35
    assert layout.kinds == ("drink_can", "glass_bottle")
    assert layout.camera.width == 320 and layout.camera.height == 480


def test_yaml_file_with_bins(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("bins:\n  - {bin: glass, x: 0.0, y: -1.1}\n")
    layout = station_layout("conveyor", p)
    assert [b.bin for b in layout.bins] == ["glass"]


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("bins:\n  - {bin: glass, x: 9.0, y: 0.0}\n", "bins[0]"),
        ("bins:\n  - {bin: compost, x: 0.0, y: -1.0}\n", "bins[0].bin"),
        ("camera: {width: wide}\n", "camera.width"),
        ("belt_sped: 0.1\n", "belt_sped"),
    ],
)
def test_file_errors_name_the_field_path(tmp_path, text, field):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        station_layout("conveyor", p)
    assert e.value.field == field and str(e.value).startswith(f"{p}: {field}: ")


def test_missing_or_broken_file(tmp_path):
    with pytest.raises(WastesortError, match="not found"):
        station_layout("conveyor", tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("belt_speed = = 1")
    with pytest.raises(WastesortError, match="bad.toml"):
        station_layout("conveyor", bad)


LAYOUTS = sorted((Path(__file__).parents[1] / "docs" / "layouts").glob("*.toml"))


@pytest.mark.parametrize("path", LAYOUTS, ids=lambda p: p.name)
def test_shipped_layouts_load_and_keep_their_bins_off_the_belt(path):
    import math

    import numpy as np

    layout = station_layout("conveyor", path)
    y_lo, y_hi = layout.belt_near_y, layout.belt_near_y + layout.belt_width
    for b in layout.bins:
        c, s = math.cos(b.yaw()), math.sin(b.yaw())  # as the conveyor stands it: facing the arm
        R = np.array([[c, -s], [s, c]])
        corners = [R @ [sx * b.size[0] / 2, sy * b.size[1] / 2] + [b.x, b.y]
                   for sx in (-1, 1) for sy in (-1, 1)]  # fmt: skip
        ys = [corner[1] for corner in corners]
        assert max(ys) < y_lo or min(ys) > y_hi, f"{b.bin} bin under the belt"


def test_the_layouts_folder_is_found():
    assert len(LAYOUTS) >= 2
