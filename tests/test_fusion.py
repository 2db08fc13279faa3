"""Multi-view fusion on a rendered pedestals scene, with the simulator's masks so that only the
stages after detection are under test: projection, association, voting, centre estimate."""

from dataclasses import replace

import numpy as np
import pytest

from wastesort import stations
from wastesort.perceive.classify import DetectorClassifier, OracleClassifier, observed_item
from wastesort.perceive.fusion import Observation, associate, fuse
from wastesort.perceive.labels import MaterialLabel
from wastesort.perceive.oracle import GroundTruthMasks
from wastesort.perceive.pipeline import (
    PerceptionSettings,
    by_nearness,
    nearest_object,
    perceive,
)
from wastesort.sense.cloud import plane_from_points
from wastesort.sense.snapshot import capture_all
from wastesort.world.config_file import station_layout
from wastesort.world.taxonomy import Material


@pytest.fixture(scope="module")
def pedestals():
    st = stations.build("pedestals", station_layout("pedestals"), seed=3)
    sc = st.scene
    frames = capture_all(sc, 640, 480, ("top", "side", "left"))
    z = float(st.pedestal_tops_W[0, 2])
    corners = np.array([[0, 0, z], [1, 0, z], [0, 1, z], [1, 1, z]])
    support = plane_from_points(corners).facing(np.array([0, 0, 10.0]))
    return st, frames, support


def _true_item(obs, frames):
    """The item an observation (or an object, by its first view) shows, from the segmentation."""
    return observed_item(obs.views[0] if hasattr(obs, "views") else obs, frames)


def test_three_views_place_every_object_within_a_centimetre(pedestals):
    st, frames, support = pedestals
    kinds = [it.kind for it in st.scene.items]
    r = perceive(
        frames, GroundTruthMasks(kinds), DetectorClassifier(), PerceptionSettings(support=support)
    )
    assert len(r.objects) == len(kinds) and r.notes == []
    assert all(len(o.views) == 3 for o in r.objects)
    errors = [np.linalg.norm(o.p_WO - st.scene.p_W(_true_item(o, frames))) for o in r.objects]
    assert np.median(errors) < 0.01 and max(errors) < 0.02
    assert sorted(_true_item(o, frames) for o in r.objects) == [0, 1, 2]


def test_voting_outweighs_one_corrupted_view(pedestals):
    st, frames, support = pedestals
    kinds = [it.kind for it in st.scene.items]
    r = perceive(
        frames, GroundTruthMasks(kinds), OracleClassifier(kinds), PerceptionSettings(support)
    )
    wrong = {m: next(x for x in Material if x != m) for m in Material}
    corrupted = [
        replace(o, label=MaterialLabel.of_material(wrong[o.label.material], 1.0, "oracle"))
        if o.camera == "side"
        else o
        for o in r.observations
    ]
    side_right = [
        o.label.material == st.scene.items[_true_item(o, frames)].material
        for o in corrupted
        if o.camera == "side"
    ]
    assert not any(side_right)
    for obj in fuse(corrupted, support):
        assert obj.material == st.scene.items[_true_item(obj, frames)].material
        assert obj.disagreement and not obj.tie
        assert obj.confidence == pytest.approx(2 / 3)


def test_missing_camera_and_empty_depth_are_reported_not_fatal(pedestals):
    st, frames, support = pedestals
    kinds = [it.kind for it in st.scene.items]
    top, side, _ = frames
    blind = replace(side, depth=np.full_like(side.depth, np.nan))
    r = perceive(
        [top, None, blind],
        GroundTruthMasks(kinds),
        DetectorClassifier(),
        PerceptionSettings(support),
    )
    assert r.cameras_used == ["top"]
    assert any("no frame" in n for n in r.notes) and any("side" in n for n in r.notes)
    assert len(r.objects) == 3 and all(len(o.views) == 1 for o in r.objects)
    none = perceive([None], GroundTruthMasks(kinds), DetectorClassifier())
    assert none.objects == [] and "no usable camera" in none.notes


def test_nearest_object_is_the_one_closest_to_the_robot(pedestals):
    st, frames, support = pedestals
    kinds = [it.kind for it in st.scene.items]
    r = perceive(frames, GroundTruthMasks(kinds), DetectorClassifier(), PerceptionSettings(support))
    p_robot = np.array([st.layout.robot_x, st.layout.pedestal_y[0], 0.0])
    near = nearest_object(r.objects, p_robot)
    assert near.p_WO[1] == pytest.approx(st.layout.pedestal_y[0], abs=0.05)
    assert near.sample_points_W.shape[1] == 3 and len(near.sample_points_W) > 50
    assert near.bin == near.object.bin
    assert nearest_object([], p_robot) is None


def _obs(camera, p, material=Material.METAL, conf=0.9):
    cloud = np.asarray(p) + np.random.default_rng(0).normal(0, 0.002, (40, 3))
    return Observation(camera, cloud, MaterialLabel.of_material(material, conf, "detector"))


def test_association_keeps_neighbours_apart_and_one_view_per_object():
    obs = [
        _obs("a", [0, 0, 0]),
        _obs("b", [0.004, 0, 0]),
        _obs("a", [0.03, 0, 0]),  # a second item 3 cm away, seen by the same cameras
        _obs("b", [0.033, 0, 0]),
        _obs("c", [0.5, 0.5, 0]),
    ]
    groups = sorted(associate(obs, radius=0.05))
    assert groups == [[0, 1], [2, 3], [4]]


def test_an_even_split_is_a_tie():
    obs = [_obs("a", [0, 0, 0], Material.METAL), _obs("b", [0, 0, 0], Material.PLASTIC)]
    (obj,) = fuse(obs)
    assert obj.tie and obj.disagreement and obj.confidence == pytest.approx(0.5)


def test_a_view_with_a_few_valid_depth_pixels_is_left_out_without_a_calibrated_support(pedestals):
    st, frames, _ = pedestals
    kinds = [it.kind for it in st.scene.items]
    top, side, left = frames
    sparse = np.zeros_like(side.depth)
    sparse[0, 0] = 1.0  # one valid pixel: usable in principle, but no plane can be fitted
    r = perceive([top, replace(side, depth=sparse)], GroundTruthMasks(kinds), DetectorClassifier())
    assert any("side" in n for n in r.notes)
    assert r.cameras_used == ["top"] and len(r.objects) == 3


def test_the_nearest_object_is_one_in_full_view_where_any_is():
    near_hidden = _obs("top", np.array([[0.0, 0.0, 0.1]]))
    far_clear = _obs("top", np.array([[0.5, 0.0, 0.1]]))
    hidden = replace(near_hidden, occluded=0.6)
    objects = fuse([hidden, far_clear], None, 0.05, 0.003)
    assert sorted(o.occluded for o in objects) == [0.0, 0.6]
    near = nearest_object(objects, np.zeros(3))
    assert near.object.occluded == 0.0 and near.distance_m == pytest.approx(0.5, abs=0.01)
    # where everything is part-hidden, the nearest of them
    only = fuse([hidden], None, 0.05, 0.003)
    assert nearest_object(only, np.zeros(3)).object.occluded == 0.6


def test_objects_in_full_view_come_nearest_first():
    seen = [_obs("top", np.array([[x, 0.0, 0.1]])) for x in (0.4, 0.1, 0.25)]
    hidden = replace(_obs("top", np.array([[0.0, 0.0, 0.1]])), occluded=0.6)
    objects = fuse([*seen, hidden], None, 0.05, 0.003)
    order = by_nearness(objects, np.zeros(3))
    assert [round(o.distance_m, 2) for o in order] == [0.1, 0.25, 0.4]  # the hidden one left out
    assert by_nearness([], np.zeros(3)) == []
