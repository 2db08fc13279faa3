"""Faults injected into the runs (runs/faults.py): each does what it says at the rate given,
seeded on its own; a run with them completes with its invariants held and counts them.

The VLM faults send requests to local servers on 127.0.0.1 (one that stalls, one that answers
nonsense), and the good answers come from a local server speaking the chat-completions protocol:
no VLM is reachable from here."""

import threading
from http.server import ThreadingHTTPServer

import numpy as np
import pytest

from test_vlm import FakeVlm  # the local server that answers as a VLM would
from wastesort.errors import ConfigError
from wastesort.perceive.classify import DetectorClassifier
from wastesort.perceive.detector import Detection
from wastesort.perceive.vlm import VlmClassifier, VlmSettings
from wastesort.runs.faults import FaultRate, Faults, check_faults, parse_fault
from wastesort.runs.ledger import EventLog
from wastesort.sense.camera import RGBDFrame
from wastesort.world.taxonomy import Bin, Material


def _faults(seed=0, **rates):
    return Faults(tuple(FaultRate(k, v) for k, v in rates.items()), seed, EventLog(None))


def _frames(n=2):
    depth = np.full((60, 80), 1.5, np.float32)
    rgb = np.full((60, 80, 3), 120, np.uint8)
    return [RGBDFrame(f"cam{i}", rgb, depth, None, np.eye(3), np.eye(4)) for i in range(n)]


def _detections(n):
    mask = np.zeros((60, 80), bool)
    return [Detection("drink_can", Material.METAL, Bin.METAL, 0.9, (1, 1, 20, 20), mask)
            for _ in range(n)]  # fmt: skip


@pytest.mark.parametrize(
    "text, says",
    [
        ("camera_dropout", "write NAME=RATE"),
        ("nope=0.1", "unknown 'nope'"),
        ("mislabel=often", "fault mislabel: rate 'often' is not a number"),
    ],
)
def test_a_fault_that_is_not_name_equals_rate_is_refused_by_name(text, says):
    with pytest.raises(ConfigError, match=says):
        parse_fault(text)


@pytest.mark.parametrize(
    "faults, station, classifier, says",
    [
        ((FaultRate("mislabel", 1.5),), "conveyor", "detector", "fault mislabel: rate must be"),
        ((FaultRate("depth_noise", float("nan")),), "floor", "detector", "rate must be"),
        ((FaultRate("belt_jump", 0.1),), "floor", "detector", "conveyor station only"),
        ((FaultRate("base_push", 0.1),), "conveyor", "detector", "floor station only"),
        ((FaultRate("vlm_timeout", 0.1),), "pedestals", "oracle", "--classifier vlm only"),
        ((FaultRate("heavy", 0.1), FaultRate("heavy", 0.2)), "conveyor", "detector", "twice"),
    ],
)
def test_a_fault_out_of_range_or_off_its_station_is_refused(faults, station, classifier, says):
    with pytest.raises(ConfigError, match=says):
        check_faults(faults, station, classifier)


def test_sensing_faults_lose_frames_hole_and_noise_depth_at_their_rates():
    lost = _faults(camera_dropout=1.0).frames(_frames(), 0.0)
    assert all(f is None or not f.depth.any() for f in lost) and len(lost) == 2

    holed = _faults(depth_holes=0.3).frames(_frames(1), 0.0)[0]
    bad = ~np.isfinite(holed.depth) | (holed.depth == 0)
    assert bad.mean() == pytest.approx(0.3, abs=0.02)
    assert np.isnan(holed.depth).any() and (holed.depth == 0).any()

    noisy = _faults(depth_noise=5.0).frames(_frames(1), 0.0)[0]
    assert np.std(noisy.depth - 1.5) == pytest.approx(0.005, rel=0.05)
    assert _frames(1)[0].depth.max() == 1.5  # the camera's own frame is left as it was


def test_each_fault_draws_from_its_own_seed_so_adding_one_leaves_the_others_alone():
    alone = _faults(seed=4, depth_holes=0.2).frames(_frames(1), 0.0)[0].depth
    both = _faults(seed=4, depth_holes=0.2, detector_miss=0.5).frames(_frames(1), 0.0)[0].depth
    other = _faults(seed=5, depth_holes=0.2).frames(_frames(1), 0.0)[0].depth
    same = np.array_equal(np.isfinite(alone), np.isfinite(both))
    assert same and not np.array_equal(np.isfinite(alone), np.isfinite(other))


def test_missed_detections_and_swapped_labels_come_at_their_rates():
    class Masks:
        def detect_frames(self, frames):
            return [_detections(200) for _ in frames]

    faults = _faults(detector_miss=0.25, mislabel=1.0)
    kept = faults.masks(Masks(), lambda: 0.0).detect_frames(_frames(2))
    assert sum(map(len, kept)) == pytest.approx(300, abs=30)
    assert faults.injected["detector_miss"] == 400 - sum(map(len, kept))

    labels = faults.classifier(DetectorClassifier(), lambda: 0.0).labels(
        _frames(1)[0], _detections(50))
    assert all(lb.bin is not Bin.METAL and lb.source == "fault" for lb in labels)
    assert faults.injected["mislabel"] == 50


@pytest.fixture
def good_vlm():
    FakeVlm.reply = '{"name": "soda can", "category": "metal"}'
    FakeVlm.delay_s, FakeVlm.requests, FakeVlm.keys = 0.0, [], []
    srv = ThreadingHTTPServer(("127.0.0.1", 0), FakeVlm)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{srv.server_address[1]}/v1"
    srv.shutdown()
    srv.server_close()


@pytest.mark.parametrize("fault, reason", [("vlm_garbage", "malformed"),
                                           ("vlm_timeout", "APITimeoutError")])  # fmt: skip
def test_vlm_faults_reach_a_misbehaving_local_server_and_the_labels_fall_back(
    good_vlm, fault, reason
):
    settings = VlmSettings("fake-vlm", good_vlm, timeout_s=0.5, retries=0, concurrency=2)
    vlm = VlmClassifier(settings)
    faults = _faults(**{fault: 0.5})
    vlm.client = faults.vlm_client(vlm.client, settings.timeout_s, lambda: 0.0)
    frame = _frames(1)[0]
    frame = RGBDFrame("cam", np.random.default_rng(0).integers(0, 255, (60, 80, 3), np.uint8),
                      frame.depth, None, frame.K, frame.X_WC)  # fmt: skip
    dets = [Detection("drink_can", Material.METAL, Bin.METAL, 0.9, (x, 2, x + 9, 30),
                      np.zeros((60, 80), bool)) for x in range(0, 70, 7)]  # fmt: skip
    labels = vlm.labels(frame, dets)
    faults.close()
    n = faults.injected[fault]
    assert 0 < n < len(dets)  # some went astray, the rest to the good server
    assert vlm.stats.failures == {reason: n} and len(FakeVlm.requests) == len(dets) - n
    assert sum(lb.source == "fallback" for lb in labels) == n


def test_slippery_and_heavy_items_change_in_the_model_only_where_drawn():
    from wastesort import stations
    from wastesort.world.config_file import station_layout
    from wastesort.world.items import KIND_SPECS

    st = stations.build("pedestals", station_layout("pedestals"), 2)
    m = st.scene.model
    mu0, mass0 = m.geom_friction[:, 0].copy(), m.body_mass.copy()
    faults = _faults(slippery=1.0, heavy=1.0)
    faults.items(st.scene, 0.0)
    for it in st.scene.items:
        body = int(st.scene.item_body[it.id])
        geoms = m.geom_bodyid == body
        assert np.allclose(m.geom_friction[geoms, 0], 0.25 * mu0[geoms])
        assert (m.geom_priority[geoms] == 2).all()
        assert m.body_mass[body] == pytest.approx(2 * KIND_SPECS[it.kind].mass_kg[1])
    others = ~np.isin(np.arange(m.nbody), st.scene.item_body)
    assert np.array_equal(m.body_mass[others], mass0[others])
    assert faults.injected == {"slippery": len(st.scene.items), "heavy": len(st.scene.items)}


def test_a_shove_moves_the_floor_robots_base_and_is_logged():
    from wastesort import stations
    from wastesort.world.config_file import station_layout

    def drift(rate):
        st = stations.build("floor", station_layout("floor"), 0)
        faults = _faults(base_push=rate)
        faults.keep_up(st)
        p0 = st.base_pose()[:2].copy()
        st.set_base_velocity((0.0, 0.0, 0.0))
        farthest = 0.0
        for _ in range(round(2.0 / st.scene.model.opt.timestep)):
            st.step()
            farthest = max(farthest, float(np.linalg.norm(st.base_pose()[:2] - p0)))
        return farthest, faults.injected["base_push"]

    still, _ = drift(0.0)
    pushed, pushes = drift(2.0)
    # A shove drives the base at 0.2 m/s for 0.3 s against its servos: 6 cm.
    assert pushes >= 1 and still < 0.001 and pushed > 0.04


def test_a_conveyor_run_under_every_fault_it_takes_completes_its_books_balanced():
    """Every fault the conveyor takes, at once: the run completes with no invariant broken, and
    its summary counts what was injected and what the robot did about the belt's jumps."""
    from wastesort.runs.conveyor import RunConfig, run

    faults = tuple(parse_fault(t) for t in (
        "camera_dropout=0.5", "depth_holes=0.05", "depth_noise=2", "detector_miss=0.1",
        "mislabel=0.1", "slippery=0.3", "heavy=0.3", "belt_jump=0.2"))  # fmt: skip
    result = run(RunConfig(minutes=0.4, seed=2, masks="truth", faults=faults))
    s = result.summary
    assert s["invariant_violations"] == 0, s["invariants"]
    assert set(s["faults"]) == {f.name for f in faults}
    assert all(row["injected"] > 0 for row in s["faults"].values()), s["faults"]
    logged = {e["fault"] for e in result.events if e["event"] == "fault"}
    assert logged == set(s["faults"])
    assert s["released"] >= 1


def test_the_fault_table_compares_each_rate_with_the_same_seeds_without_faults(tmp_path):
    from wastesort.bench.faults import FaultBench, fault_table
    from wastesort.runs.conveyor import RunConfig, run

    cfg = RunConfig(minutes=0.15, masks="truth")
    bench = FaultBench(cfg, "conveyor", episodes=1, seed=7003, faults=("mislabel",))
    got = fault_table(bench, tmp_path / "faults.jsonl", None)
    assert [c["rate"] for c in got["cells"]] == [0.05, 0.2, 0.5]
    assert got["all_completed"] and got["none"]["kept"] == 1.0
    plain = run(RunConfig(minutes=0.15, masks="truth", seed=7003)).summary
    assert got["none"]["sorted_per_hour"] == plain["sorted_per_hour"]  # the same episode
    swapped = [c.get("counts", {}).get("injected", 0) for c in got["cells"]]
    assert swapped == sorted(swapped) and swapped[-1] > 0


def test_a_bad_fault_on_the_command_line_is_one_line_and_exit_2():
    from test_cli import wastesort

    for args, says in (
        (("run", "--fault", "mislabel=2"), "wastesort: fault mislabel: rate must be in [0, 1]"),
        (("run", "--fault", "dust"), "wastesort: fault: 'dust': write NAME=RATE"),
        (("bench", "faults", "--station", "floor", "--fault", "belt_jump"),
         "wastesort: fault belt_jump: acts on the conveyor station only"),
    ):  # fmt: skip
        r = wastesort(*args)
        assert r.returncode == 2 and r.stderr.startswith(says), r.stderr
        assert r.stderr.count("\n") == 1
