"""Props (a mug, a bucket, an open box) are wider than the 2F-85's stroke, open where they look
open, and stand upright where the grasp bench puts them, seen by the cameras."""

import subprocess
import sys

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from wastesort.bench.grasp import GraspBench, scene
from wastesort.errors import ConfigError
from wastesort.world.items import add_item_body
from wastesort.world.props import PROP_SPECS, generate_prop
from wastesort.world.taxonomy import KINDS, PROPS

STROKE_M = 0.085  # the Robotiq 2F-85's
HULL_PROUD_M = 0.003  # how far a hull may stand inside the inner wall the camera sees


def _inside(hull, p) -> bool:
    eq = ConvexHull(hull.vertices).equations
    return bool(np.all(eq[:, :3] @ p + eq[:, 3] <= 1e-9))


def _interior_axis(prop):
    """(x, y) of the interior's centre and the floor's top: the base is always the first hull."""
    base = prop.hulls[0]
    return base.bounds.mean(0)[:2], base.bounds[1, 2]


def test_props_are_not_waste_kinds():
    assert tuple(PROP_SPECS) == PROPS and not set(PROPS) & set(KINDS)


@pytest.mark.parametrize("name", PROPS)
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_generated_prop_keeps_its_ranges_and_is_wider_than_the_stroke(name, seed):
    prop = generate_prop(name, np.random.default_rng(seed))
    spec = PROP_SPECS[name]
    lo, hi = np.array(spec.extents_m).T
    assert np.all(prop.extents >= lo - 1e-12) and np.all(prop.extents <= hi + 1e-12), prop.extents
    assert min(prop.extents[:2]) > STROKE_M
    assert spec.mass_kg[0] <= prop.mass <= spec.mass_kg[1], prop.mass
    assert 0.4 <= spec.friction[0] <= prop.friction <= spec.friction[1] <= 0.7
    assert prop.kind == name
    np.testing.assert_allclose(prop.visual.bounds.sum(axis=0), 0, atol=1e-9)  # bbox-centred
    assert all(h.is_convex for h in prop.hulls)
    hull_bounds = np.array([h.bounds for h in prop.hulls])
    np.testing.assert_allclose(hull_bounds[:, 0].min(0), prop.visual.bounds[0], atol=1e-9)
    np.testing.assert_allclose(hull_bounds[:, 1].max(0), prop.visual.bounds[1], atol=1e-9)
    # Above the floor, on the axis, just over the floor and halfway up: inside no hull.
    xy, floor = _interior_axis(prop)
    for z in (floor + 0.005, (floor + prop.visual.bounds[1, 2]) / 2):
        assert not any(_inside(h, np.r_[xy, z]) for h in prop.hulls), (xy, z)


@pytest.mark.parametrize("name", PROPS)
@pytest.mark.parametrize("seed", [0, 1])
def test_the_collision_is_as_open_inside_as_the_prop_looks(name, seed):
    """Rays from the interior's axis, halfway up, meet the hulls no more than 3 mm before the
    inner wall the camera sees (room for a pad inside the wall), and the prop weighs its mass
    and stands where it is set down."""
    prop = generate_prop(name, np.random.default_rng(seed))
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    add_item_body(spec, prop, "prop", pos=(0, 0, prop.extents[2] / 2 + 0.002))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = model.body("prop").id
    assert model.body_mass[body] == pytest.approx(prop.mass, rel=1e-6)
    xy, floor = _interior_axis(prop)
    p0 = np.r_[xy, (floor + prop.visual.bounds[1, 2]) / 2] + data.xpos[body]
    visual = model.geom("prop/visual").id
    hulls = [model.geom(f"prop/hull{k}").id for k in range(len(prop.hulls))]
    # Off the seams, where two sectors share an edge and a ray may slip between their triangles.
    for a in np.linspace(0, 2 * np.pi, 16, endpoint=False) + 0.05:
        u = np.array([np.cos(a), np.sin(a), 0.0])
        seen = mujoco.mj_rayMesh(model, data, visual, p0, u)
        felt = [d for g in hulls if (d := mujoco.mj_rayMesh(model, data, g, p0, u)) >= 0]
        assert seen > 0.03 and min(felt) >= seen - HULL_PROUD_M, (np.degrees(a), seen, felt)
    mujoco.mj_step(model, data, nstep=round(1.0 / model.opt.timestep))
    assert data.xmat[body][8] > np.cos(np.radians(2)) and np.linalg.norm(data.qvel[:3]) < 0.02


@pytest.mark.parametrize(("station", "index"), [("pedestals", 0), ("pedestals", 1),
                                                ("pedestals", 2), ("conveyor", 1)])  # fmt: skip
def test_a_prop_stands_upright_alone_and_the_cameras_see_it(station, index):
    s = scene(GraspBench("gpd", station, trials=3, seed=2000, objects="props"), index, None)
    sc = s.station.scene
    assert [it.kind for it in sc.items] == [PROPS[index]]
    X_WO = sc.X_W(0)
    assert np.degrees(np.arccos(X_WO[2, 2])) < 10.0
    assert len(s.objects) == 1 and s.target is not None and s.item == 0
    p_O = (s.target.object.p_W - X_WO[:3, 3]) @ X_WO[:3, :3]
    half = np.asarray(sc.items[0].extents) / 2 + 0.005
    assert np.all(np.abs(p_O) <= half), (p_O.min(0), p_O.max(0), half)
    assert len(p_O) > 300


def test_unknown_objects_are_a_config_error_naming_the_field():
    with pytest.raises(ConfigError, match="objects"):
        GraspBench(objects="crates").validate()
    r = subprocess.run(
        [sys.executable, "-m", "wastesort.cli", "bench", "grasp", "--objects", "crates"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and r.stderr.startswith("wastesort: objects:"), r.stderr
