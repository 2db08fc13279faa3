"""The three stations in real MuJoCo: physics, contents, cameras, determinism."""

import mujoco
import numpy as np
import pytest

from wastesort import stations
from wastesort.sense.camera import RGBDCamera
from wastesort.world.config_file import station_layout
from wastesort.world.items import KIND_SPECS
from wastesort.world.parts import add_floor
from wastesort.world.scene import compile_scene, new_world_spec
from wastesort.world.spawn import add_items
from wastesort.world.taxonomy import KINDS

SMALL = {"width": 160, "height": 120}


def small(station, **kw):
    layout = station_layout(station, **kw)
    layout.camera.width, layout.camera.height = SMALL["width"], SMALL["height"]
    return layout


@pytest.mark.parametrize(("speed", "seconds"), [(0.2, 10.0), (0.5, 2.0)])  # 2 m on a 3 m belt
def test_conveyor_carries_items_at_belt_speed(speed, seconds):
    # Flat, stable kinds so nothing rolls: the test is about the belt, not about cans.
    layout = small(
        "conveyor",
        belt_speed=speed,
        items=4,
        items_on_belt=4,
        feed_rate=0.0,
        kinds=("cardboard_box", "drink_carton"),
    )
    st = stations.build("conveyor", layout, seed=1)
    st.run(0.5)  # reach belt speed
    x0 = np.array([st.scene.p_W(i)[0] for i in range(4)])
    st.run(seconds)
    dx = np.array([st.scene.p_W(i)[0] for i in range(4)]) - x0
    on_belt = x0 + speed * seconds < layout.belt_length / 2 - 0.1
    assert on_belt.sum() >= 2
    v = dx[on_belt] / seconds
    np.testing.assert_allclose(v, speed, rtol=0.10)


def test_belt_surface_covers_the_visible_belt_at_every_slide_position():
    # An end left bare before a wrap would let items fall in front of the belt box; the wrap
    # would then move the box into them and stall the belt.
    layout = small("conveyor", items=1, items_on_belt=0)
    st = stations.build("conveyor", layout, seed=0)
    m, d = st.scene.model, st.scene.data
    g = m.geom("belt/surface")
    for q in np.linspace(0.0, st.belt.period, 11)[:-1]:
        d.joint(st.belt.joint).qpos[0] = q
        mujoco.mj_forward(m, d)
        x, half = d.geom_xpos[g.id][0], g.size[0]
        assert x - half <= -layout.belt_length / 2 + 1e-9
        assert x + half >= layout.belt_length / 2 - 1e-9


def test_belt_wrap_is_invisible_to_the_camera():
    st = stations.build("conveyor", small("conveyor", items=1, items_on_belt=0), seed=0)
    m, d = st.scene.model, st.scene.data
    cam = RGBDCamera(m, "overhead", 320, 240)

    def image_at(q):
        d.joint(st.belt.joint).qpos[0] = q
        mujoco.mj_forward(m, d)
        return cam.capture(d, st.scene.geom_item).rgb.astype(float)

    base = image_at(0.0)
    wrapped = np.abs(image_at(st.belt.period) - base).mean()
    half = np.abs(image_at(st.belt.period / 2) - base).mean()
    cam.close()
    assert wrapped < 2.0 < half  # sub-pixel resampling only, versus a visible shift


def test_conveyor_feeds_items_at_its_rate():
    layout = small("conveyor", items=10, items_on_belt=0, feed_rate=2.0)
    st = stations.build("conveyor", layout, seed=2)
    st.run(2.0)
    fed = layout.items - len(st.parked)
    assert fed in (4, 5)
    on_belt = [i for i in range(10) if i not in st.parked]
    for i in on_belt:
        p = st.scene.p_W(i)
        assert abs(p[1] - st.belt.y_center) < layout.belt_width / 2
        assert p[2] > layout.belt_top_z


def test_heap_comes_to_rest_without_deep_interpenetration():
    rng = np.random.default_rng(7)
    spec = new_world_spec("heap")
    add_floor(spec, 3.0)
    kinds = tuple(KINDS[i % len(KINDS)] for i in range(12))
    parked = [(np.array([3.0 * i, 5.0, 0.5]), np.array([1.0, 0, 0, 0])) for i in range(12)]
    items, _ = add_items(spec, rng, kinds, parked)
    scene = compile_scene(spec, items, [], [])
    # Three layers of 2 × 2 over one spot, each cell as wide as its largest item: a dumped heap.
    z = 0.0
    for layer in range(3):
        group = items[4 * layer : 4 * layer + 4]
        cell = max(max(it.extents) for it in group) + 0.01
        for k, it in enumerate(group):
            x, y = (k % 2 - 0.5) * cell, (k // 2 - 0.5) * cell
            scene.set_item_pose(it.id, (x, y, z + cell / 2 + 0.01), (1.0, 0, 0, 0))
        z += cell + 0.02
    m, d = scene.model, scene.data
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    deepest = 0.0
    for _ in range(int(6.0 / m.opt.timestep)):  # round items may roll a few seconds
        mujoco.mj_step(m, d)
        if d.ncon:
            deepest = min(deepest, float(d.contact.dist[: d.ncon].min()))
    assert deepest > -0.01  # never more than 1 cm into each other, even while falling
    assert d.contact.dist[: d.ncon].min() > -0.002  # and at rest, at most 2 mm
    kinetic = d.energy[1]
    assert kinetic < 1e-3  # J: at rest
    assert max(scene.item_speed(i) for i in range(12)) < 0.05
    for i in range(12):
        assert scene.p_W(i)[2] > 0.0


@pytest.mark.parametrize("name", ["conveyor", "pedestals", "floor"])
def test_station_has_robot_items_bins_and_cameras(name):
    st = stations.build(name, small(name), seed=0)
    m = st.scene.model
    assert m.nu >= 7  # arm joints + gripper (+ belt or base)
    assert st.scene.items and st.scene.bins and st.scene.cameras
    assert {b.bin.value for b in st.scene.bins} >= {"paper", "metal", "plastic"}
    cam = RGBDCamera(m, st.scene.cameras[0], **SMALL)
    frame = cam.capture(st.scene.data, st.scene.geom_item)
    cam.close()
    assert frame.rgb.shape == (120, 160, 3) and frame.rgb.std() > 5
    assert (frame.seg >= 0).any(), "the sensor camera sees at least one item"


def test_pedestal_items_rest_on_their_pedestals():
    layout = small("pedestals")
    st = stations.build("pedestals", layout, seed=4)
    st.run(1.0)
    for it, top in zip(st.scene.items, st.pedestal_tops_W):
        p = st.scene.p_W(it.id)
        assert np.linalg.norm(p[:2] - top[:2]) < layout.pedestal_size[0] / 2
        assert p[2] > top[2]
        # Its true shape, as the grasp bench judges outcomes by: on the pedestal, its box wide.
        v = st.scene.item_vertices_W(it.id)
        assert v[:, 2].min() == pytest.approx(top[2], abs=0.003)
        X = st.scene.X_W(it.id)
        np.testing.assert_allclose(np.ptp((v - X[:3, 3]) @ X[:3, :3], 0), it.extents, atol=0.001)


def test_floor_base_moves_at_commanded_velocity():
    st = stations.build("floor", small("floor"), seed=0)
    st.set_base_velocity((0.3, -0.2, 0.0))
    st.run(0.5)
    q0 = st.scene.data.joint("base/x").qpos[0], st.scene.data.joint("base/y").qpos[0]
    st.run(1.0)
    q1 = st.scene.data.joint("base/x").qpos[0], st.scene.data.joint("base/y").qpos[0]
    np.testing.assert_allclose(np.subtract(q1, q0), (0.3, -0.2), atol=0.02)


def test_depth_back_projects_onto_the_item():
    st = stations.build("pedestals", small("pedestals"), seed=5)
    cam = RGBDCamera(st.scene.model, "top", 320, 240)
    f = cam.capture(st.scene.data, st.scene.geom_item)
    cam.close()
    item = int(np.bincount(f.seg[f.seg >= 0]).argmax())
    v, u = np.nonzero(f.seg == item)
    z = f.depth[v, u]
    p_C = np.linalg.inv(f.K) @ np.vstack([u + 0.5, v + 0.5, np.ones_like(u)]) * z
    p_W = (f.X_WC[:3, :3] @ p_C).T + f.X_WC[:3, 3]
    centre = st.scene.p_W(item)
    reach = 0.5 * np.linalg.norm(st.scene.items[item].extents) + 0.01
    assert np.all(np.linalg.norm(p_W - centre, axis=1) < reach)


def test_same_seed_same_images_other_seed_other_images():
    def frame(seed):
        st = stations.build("conveyor", small("conveyor", items=4, items_on_belt=3), seed=seed)
        cam = RGBDCamera(st.scene.model, "overhead", **SMALL)
        f = cam.capture(st.scene.data, st.scene.geom_item)
        cam.close()
        return f

    a, b, c = frame(11), frame(11), frame(12)
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.seg, b.seg)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert not np.array_equal(a.rgb, c.rgb)


def test_every_kind_is_generated():
    assert set(KIND_SPECS) == set(KINDS)
