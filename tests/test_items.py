"""Procedural items keep their declared sizes and masses, and behave as rigid shells in MuJoCo."""

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wastesort.errors import ConfigError
from wastesort.world.items import CUP_WALL_SECTORS, KIND_SPECS, add_item_body, generate_item
from wastesort.world.parts import add_belt, add_floor
from wastesort.world.taxonomy import KINDS

MM = 0.003  # compiled geometry may differ from the trimesh one by float rounding, never by more


def _compile(items):
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    for k, item in enumerate(items):
        add_item_body(spec, item, f"item{k}", pos=(0.3 * k, 0, 0.3 + item.extents[2] / 2))
    return spec.compile()


def _collision_bounds(model, body):
    """Bounding box, in the body frame, of the body's compiled collision meshes."""
    points = []
    for g in np.flatnonzero(model.geom_bodyid == body):
        if model.geom_contype[g] == 0:
            continue
        mesh = model.geom_dataid[g]
        adr, n = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        points.append(model.mesh_vert[adr : adr + n] @ rot.reshape(3, 3).T + model.geom_pos[g])
    points = np.vstack(points)
    return points.min(0), points.max(0)


def test_every_kind_has_one_spec():
    assert tuple(KIND_SPECS) == KINDS
    assert all(KIND_SPECS[k].kind == k for k in KINDS)


@pytest.mark.parametrize("kind", KINDS)
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_generated_item_keeps_its_declared_ranges(kind, seed):
    item = generate_item(kind, np.random.default_rng(seed))
    spec = KIND_SPECS[kind]
    lo, hi = np.array(spec.extents_m).T
    assert np.all(item.extents >= lo - 1e-12) and np.all(item.extents <= hi + 1e-12), item.extents
    assert spec.mass_kg[0] <= item.mass <= spec.mass_kg[1], item.mass
    assert spec.friction[0] <= item.friction <= spec.friction[1]
    np.testing.assert_allclose(item.visual.bounds.sum(axis=0), 0, atol=1e-9)  # bbox-centred
    most = 1 + CUP_WALL_SECTORS if kind in ("paper_cup", "plastic_cup") else 2
    assert 1 <= len(item.hulls) <= most and all(h.is_convex for h in item.hulls)
    hull_bounds = np.array([h.bounds for h in item.hulls])
    np.testing.assert_allclose(hull_bounds[:, 0].min(0), item.visual.bounds[0], atol=1e-9)
    np.testing.assert_allclose(hull_bounds[:, 1].max(0), item.visual.bounds[1], atol=1e-9)
    assert len(item.visual.vertices) <= 600
    assert item.uv.shape == (len(item.visual.vertices), 2) and np.all(np.isfinite(item.uv))
    assert item.texture.shape == (64, 64, 3) and item.texture.dtype == np.uint8


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dropped_item_has_its_mass_and_box_and_comes_to_rest(kind, seed):
    item = generate_item(kind, np.random.default_rng(seed))
    model = _compile([item])
    body = model.body("item0").id
    assert model.body_mass[body] == pytest.approx(item.mass, rel=1e-6)
    lo, hi = _collision_bounds(model, body)
    np.testing.assert_allclose(hi - lo, item.extents, atol=MM)
    np.testing.assert_allclose((hi + lo) / 2, 0, atol=MM)
    declared = np.array(KIND_SPECS[kind].extents_m)
    assert np.all(hi - lo >= declared[:, 0] - MM) and np.all(hi - lo <= declared[:, 1] + MM)

    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=round(2.0 / model.opt.timestep))
    assert np.linalg.norm(data.qvel[:3]) < 0.05
    assert data.ncon > 0 and data.contact.dist[: data.ncon].min() > -0.005
    assert data.xpos[body][2] > 0


def test_inertia_is_a_hollow_shell():
    item = generate_item("food_can", np.random.default_rng(3))
    model = _compile([item])
    izz = model.body_inertia[model.body("item0").id][2]
    radius = item.extents[0] / 2
    # A solid cylinder has m r^2 / 2; the wall of a hollow one alone has m_wall r^2.
    assert izz > 0.7 * item.mass * radius**2


def test_body_is_named_and_wired_as_documented():
    item = generate_item("plastic_bottle", np.random.default_rng(0))
    model = _compile([item, generate_item("plastic_bottle", np.random.default_rng(1))])
    assert model.joint("item0/free").type == mujoco.mjtJoint.mjJNT_FREE
    visual = model.geom("item0/visual")
    assert (visual.contype[0], visual.conaffinity[0], visual.group[0]) == (0, 0, 2)
    assert model.mat_texid[visual.matid[0], mujoco.mjtTextureRole.mjTEXROLE_RGB] >= 0
    assert model.mesh_texcoordnum[visual.dataid[0]] == len(item.visual.vertices)
    assert len(item.hulls) == 2  # body and neck
    for k in range(2):
        hull = model.geom(f"item0/hull{k}")
        assert hull.group[0] == 3 and hull.condim[0] == 4
        np.testing.assert_allclose(hull.friction, [item.friction, 0.005, 0.0001])


@pytest.mark.parametrize("kind", ["paper_cup", "plastic_cup"])
def test_a_cup_is_open_at_the_top(kind):
    """A marble dropped into an upright cup comes to rest on its inner bottom, as the depth
    camera, which sees into the cup, says it would; one hull would hold it on a lid."""
    item = generate_item(kind, np.random.default_rng(4))
    model_spec = mujoco.MjSpec()
    model_spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    add_item_body(model_spec, item, "cup", pos=(0, 0, item.extents[2] / 2))
    marble = model_spec.worldbody.add_body(name="marble", pos=[0, 0, item.extents[2] + 0.03])
    marble.add_freejoint()
    marble.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.006, 0, 0], mass=0.002)
    model = model_spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=round(1.5 / model.opt.timestep))
    top = data.xpos[model.body("cup").id][2] + item.extents[2] / 2
    assert data.xpos[model.body("marble").id][2] < top - 0.5 * item.extents[2]


@pytest.mark.parametrize("surface", ["belt", "floor"])
def test_a_can_rolled_on_a_support_comes_to_rest(surface):
    """The belt's rubber and the floor resist rolling. Without it (MuJoCo's contacts have no
    rolling friction below condim 6) a can rolled at 0.3 m/s took 3.8 s and 0.39 m to stop on
    its facets alone, and in the grasp bench's heaps half the scenes still had an item rolling
    after 4 s of settling."""
    spec = mujoco.MjSpec()
    spec.option.cone, spec.option.impratio = mujoco.mjtCone.mjCONE_ELLIPTIC, 10.0
    top = 0.0
    if surface == "floor":
        add_floor(spec, 20.0)
    else:
        spec.add_material(name="belt")
        top = 0.5
        add_belt(spec, 4.0, 0.5, top, 0.0, "belt")
    item = generate_item("drink_can", np.random.default_rng(0))
    r = item.extents[0] / 2
    # Lying, its axis along y, rolling along x at 0.3 m/s.
    add_item_body(spec, item, "can", pos=(0, 0, top + r + 0.001), quat=(0.7071068, 0.7071068, 0, 0))
    model = spec.compile()
    data = mujoco.MjData(model)
    can = model.joint("can/free")
    data.qvel[can.dofadr[0] : can.dofadr[0] + 6] = [0.3, 0, 0, 0, 0, -0.3 / r]  # spin: body frame
    mujoco.mj_step(model, data, nstep=round(2.5 / model.opt.timestep))
    assert np.linalg.norm(data.qvel[can.dofadr[0] : can.dofadr[0] + 3]) < 0.005
    assert 0.1 < data.qpos[can.qposadr[0]] < 0.3  # it rolled, and then it stopped


def test_thirty_items_compile_together():
    rng = np.random.default_rng(7)
    model = _compile([generate_item(KINDS[k % len(KINDS)], rng) for k in range(30)])
    assert model.nbody == 31


@pytest.mark.parametrize("kind", KINDS)
def test_seed_decides_the_item(kind):
    def vertices(seed):
        return generate_item(kind, np.random.default_rng(seed)).visual.vertices

    np.testing.assert_array_equal(vertices(5), vertices(5))
    assert vertices(5).shape != vertices(6).shape or not np.allclose(vertices(5), vertices(6))


def test_unknown_kind_is_a_config_error_naming_kind():
    with pytest.raises(ConfigError, match="kind") as err:
        generate_item("tyre", np.random.default_rng(0))
    assert err.value.field == "kind"
