"""The main job, `wastesort run`, end to end in real MuJoCo: a short stretch of belt sorting with
the simulator's masks (the detector's own quality is measured apart; see MODEL_CARD.md)."""

import json
import subprocess
import sys

import mujoco
import pytest

from wastesort.bench.episodes import EpisodeBench, settings
from wastesort.lock import UNLOCKED, installed_lock
from wastesort.runs.conveyor import RunConfig, run
from wastesort.tasks import Task, Where, run_tasks

KEYS = (
    "station", "placement", "seed", "sim_seconds", "wall_seconds", "items_seen",
    "grasps_attempted", "grasps_succeeded", "released", "landed_correct", "landed_wrong",
    "missed_bins", "dropped", "grasps_per_hour", "tosses_per_hour", "sorted_per_hour",
    "toss_accuracy", "sort_accuracy", "purity_by_bin",
)  # fmt: skip


def jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def wastesort(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "wastesort.cli", *args], capture_output=True,
                          text=True, cwd=cwd)  # fmt: skip


@pytest.fixture(scope="module")
def toss_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    p = wastesort("run", "--minutes", "0.4", "--masks", "truth", "--seed", "3", "--out", str(out),
                  "--json")  # fmt: skip
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout), out


def test_the_run_sorts_items_off_the_moving_belt_and_its_books_add_up(toss_run):
    s, out = toss_run
    assert all(k in s for k in KEYS)
    assert s["sim_seconds"] >= 24.0
    assert s["grasps_succeeded"] >= 2  # it does pick items that ride the belt
    assert s["landed_correct"] >= 1  # and some land in the right bin
    assert s["grasps_succeeded"] <= s["grasps_attempted"]
    assert s["released"] + s["dropped"] <= s["grasps_succeeded"]
    assert s["landed_correct"] + s["landed_wrong"] + s["missed_bins"] <= s["released"]
    per_hour = 3600 * s["landed_correct"] / s["sim_seconds"]
    assert s["sorted_per_hour"] == pytest.approx(per_hour, 0.01)
    assert abs(s["belt_speed_estimate"] - 0.2) < 0.02  # two looks a second apart, then refined
    assert s["invariant_violations"] == 0, s["invariants"]
    lots = jsonl(out / "lots.jsonl")
    for lot in lots:
        if lot["fate"] == "sorted":
            assert lot["landed_in"] == f"bin_{lot['bin']}"
        if lot["fate"] == "wrong_bin":
            assert lot["landed_in"] != f"bin_{lot['bin']}"


def test_the_runs_time_budget_adds_up_to_its_length(toss_run):
    s, _ = toss_run
    b = s["time_budget_s"]
    assert sum(b.values()) == pytest.approx(s["sim_seconds"], abs=0.05)
    assert b["to_item"] > 0 and b["close_and_lift"] > 0 and b["measure_belt"] > 1.0


def test_the_run_writes_its_events_plots_and_summary(toss_run):
    s, out = toss_run
    events = jsonl(out / "events.jsonl")
    kinds = {e["event"] for e in events}
    assert {"belt_speed", "reach", "grasped", "released"} <= kinds
    assert [e["t"] for e in events if e["event"] == "reach"] == sorted(
        e["t"] for e in events if e["event"] == "reach"
    )
    assert json.loads((out / "summary.json").read_text())["released"] == s["released"]
    for name in ("throughput.png", "landings.png"):
        assert (out / name).stat().st_size > 5000


def test_each_close_logs_the_items_true_width_across_the_pads_against_the_planned_one(toss_run):
    s, out = toss_run
    events = jsonl(out / "events.jsonl")
    closes = [e for e in events if e["event"] == "close" and "true_width_m" in e]
    held = {e["lot"] for e in events if e["event"] == "grasped"}
    assert closes and held
    for e in closes:
        # The seen points lie on the item, so the planned width is no wider than it, within
        # the depth noise; an item held between the pads is not much wider than their stroke.
        assert 0.0 < e["planned_width_m"] <= e["true_width_m"] + 0.005
        if e["lot"] in held:
            assert e["true_width_m"] < 0.10
    assert s["pad_on_item_at_close"] == sum(e["pad_on_item"] for e in closes)


def test_a_run_is_the_same_for_the_same_seed():
    cfg = RunConfig(minutes=0.15, masks="truth", seed=11, placement="place")
    a, b = run(cfg).summary, run(cfg).summary
    a.pop("wall_seconds"), b.pop("wall_seconds")
    assert a == b
    assert a["grasps_attempted"] >= 1


def decisions_seen_and_blind(run_fn, cfg, acts, monkeypatch):
    """(the run's decisions as (event, time), the same with the simulator's truth cut off from
    the robot: which body the pads hold, which item a mask shows), and the blind run."""
    import wastesort.runs.eyes as eyes
    from wastesort.motion.gripper import Gripper

    seen = run_fn(cfg)
    monkeypatch.setattr(Gripper, "held_body", lambda self, data, min_force_n=0.5: None)
    monkeypatch.setattr(eyes, "observed_item", lambda obs, frames: -1)
    blind = run_fn(cfg)
    decisions = [[(e["event"], e["t"]) for e in r.events if e["event"] in acts]
                 for r in (seen, blind)]  # fmt: skip
    assert blind.summary["items_seen"] == 0 < seen.summary["items_seen"]
    return decisions


def test_the_conveyor_robot_decides_the_same_with_the_simulators_truth_hidden(monkeypatch):
    """Which body the pads hold and which item a mask shows are the books' alone: with both cut
    off, the robot measures the belt, waits, reaches and grasps at exactly the same times."""
    acts = ("belt_speed", "idle", "wait", "reach", "grasped", "grasp_failed", "place_instead")
    cfg = RunConfig(minutes=0.15, masks="truth", seed=11, placement="place")
    decisions = decisions_seen_and_blind(run, cfg, acts, monkeypatch)
    assert decisions[0] == decisions[1]
    assert any(e == "grasped" for e, _ in decisions[0])


@pytest.mark.parametrize(
    "args, field",
    [
        (["--placement", "fling"], "placement"),
        (["--station", "garage"], "station"),
        (["--belt-speed", "3"], "belt_speed"),
        (["--model", "no_such.onnx"], "no_such.onnx"),
        (["--schedule", "random"], "schedule"),
        (["--throw", "lob"], "throw"),
        (["--item-velocity", "guess"], "item_velocity"),
        (["--config", "no_such_layout.toml"], "no_such_layout.toml"),
    ],
)
def test_bad_run_settings_get_one_line_naming_the_field(args, field):
    p = wastesort("run", "--minutes", "0.1", *args)
    assert p.returncode == 2
    assert field in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_bench_run_resumes_without_redoing_episodes(tmp_path):
    out = tmp_path / "episodes.jsonl"
    args = ["bench", "run", "--episodes", "1", "--minutes", "0.1", "--placement", "place",
            "--masks", "truth", "--out", str(out), "--json"]  # fmt: skip
    first = wastesort(*args)
    assert first.returncode == 0, first.stderr
    rows = out.read_text().splitlines()
    assert len(rows) == 1
    again = wastesort(*args)
    assert again.returncode == 0, again.stderr
    assert out.read_text().splitlines() == rows  # nothing run twice
    a, b = json.loads(first.stdout), json.loads(again.stdout)
    assert a["place"] == b["place"]
    row = json.loads(rows[0])
    assert a["place"]["grasps_attempted"] == row["grasps_attempted"]
    assert row["grasps_attempted"] >= 1


def test_the_bench_pools_each_placements_time_budget_over_its_grasps_tried():
    """Seconds per grasp tried, per state: each placement's episodes' budgets summed, over the
    grasps they tried (not those that held, and not an average of per-episode ratios)."""
    from wastesort.bench.episodes import MEASURES, aggregate

    def row(episode, placement, tried, budget, per_hour):
        counts = dict.fromkeys(("released", "landed_in_target", "landed_correct",
                                "landed_wrong", "missed_bins", "dropped", "passed"), 0)  # fmt: skip
        return dict.fromkeys(MEASURES, 0.0) | counts | {
            "episode": episode, "placement": placement, "grasps_attempted": tried,
            "grasps_succeeded": tried - 1, "time_budget_s": budget, "sorted_per_hour": per_hour,
        }  # fmt: skip

    rows = [row(0, "toss", 2, {"to_item": 3.0, "idle": 1.0}, 10.0),
            row(1, "toss", 3, {"to_item": 2.0, "close_and_lift": 5.0}, 20.0),
            row(0, "place", 1, {"to_item": 4.0}, 5.0)]  # fmt: skip
    out = aggregate(rows, EpisodeBench(episodes=2))
    assert out["toss"]["seconds_per_grasp_by_state"] == {"to_item": 1.0, "idle": 0.2,
                                                         "close_and_lift": 1.0}  # fmt: skip
    assert out["place"]["seconds_per_grasp_by_state"] == {"to_item": 4.0}
    assert out["toss"]["grasps_attempted"] == 5 and out["toss_over_place"] == 3.0
    assert out["lock"] == installed_lock()


def test_bench_rows_from_another_install_are_not_resumed(tmp_path):
    bench = EpisodeBench(episodes=1)
    mine = settings(bench)
    assert mine["versions"]["mujoco"] == mujoco.__version__
    assert mine["lock"] == installed_lock() != UNLOCKED
    other = mine | {"versions": mine["versions"] | {"mujoco": "0.0.1"}}
    unlocked = mine | {"lock": UNLOCKED}
    out = tmp_path / "episodes.jsonl"
    rows = [{"episode": 0, "placement": "toss", "settings": other},
            {"episode": 0, "placement": "drop", "settings": unlocked},
            {"episode": 0, "placement": "place", "settings": mine}]  # fmt: skip
    out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    ran = []
    tasks = [Task({"episode": 0, "placement": p}, 0, lambda p=p: ran.append(p) or {})
             for p in ("toss", "drop", "place")]  # fmt: skip
    run_tasks(tasks, Where(), out, mine)
    assert ran == ["toss", "drop"]


def test_bench_offsets_rejects_a_belt_speed_it_cannot_run():
    p = wastesort("bench", "offsets", "--speed", "0.0", "--minutes", "0.1")
    assert p.returncode == 2 and "speed" in p.stderr


def test_cycle_times_are_read_from_the_event_log():
    from wastesort.runs.report import cycle_times

    events = [{"t": 1.0, "event": "reach"}, {"t": 1.5, "event": "close"},
              {"t": 3.0, "event": "grasped"}, {"t": 4.5, "event": "released"},
              {"t": 5.0, "event": "reach"}, {"t": 6.0, "event": "grasp_failed"},
              {"t": 7.0, "event": "reach"}, {"t": 9.0, "event": "grasped"},
              {"t": 9.5, "event": "dropped"}]  # fmt: skip
    assert cycle_times(events) == {"pick_s_median": 2.0, "release_s_median": 1.5}


def test_the_time_budget_charges_each_state_until_the_next_and_adds_up():
    from wastesort.runs.report import time_budget

    events = [{"t": 3.0, "event": "belt_speed"}, {"t": 3.1, "event": "seen", "lot": 4},
              {"t": 3.2, "event": "reach"}, {"t": 4.4, "event": "close"},
              {"t": 5.0, "event": "grasped"}, {"t": 6.5, "event": "released"},
              {"t": 6.7, "event": "reach"}, {"t": 7.9, "event": "close"},
              {"t": 8.5, "event": "grasp_failed"}, {"t": 8.6, "event": "idle"},
              {"t": 9.0, "event": "dropped", "lot": 1, "landed_in": None}]  # fmt: skip
    b = time_budget(events, t0=0.5, t_end=10.0)
    assert b == pytest.approx({"measure_belt": 2.5, "look": 0.4, "to_item": 2.4,
                               "close_and_lift": 1.2, "to_release": 1.5, "after_miss": 0.1,
                               "idle": 1.4})  # fmt: skip
    assert sum(b.values()) == pytest.approx(10.0 - 0.5)


def test_a_run_video_holds_both_cameras_side_by_side(tmp_path):
    import imageio.v3 as iio

    from wastesort import stations
    from wastesort.runs.video import Video
    from wastesort.world.config_file import station_layout

    st = stations.build("conveyor", station_layout("conveyor", items_on_belt=2), 0)
    video = Video(("overhead", "side"), fps=10, size=(160, 120))
    for _ in range(round(0.5 / st.scene.model.opt.timestep)):
        st.step()
        video.step(st)
    path = video.write(tmp_path / "run.mp4")
    video.close()
    frames = iio.imread(path)
    assert len(frames) == len(video.frames) >= 5
    assert frames.shape[1:3] == (120, 320)  # two 160 × 120 views side by side


def test_an_occlusion_share_outside_zero_to_one_is_refused_by_name():
    from wastesort.errors import ConfigError

    with pytest.raises(ConfigError, match="max_occluded"):
        RunConfig(max_occluded=1.5).validate()
    RunConfig(max_occluded=0.0).validate()


def test_a_layout_file_places_the_runs_bins_and_cannot_set_the_belt_speed(tmp_path):
    from wastesort import stations
    from wastesort.errors import ConfigError

    f = tmp_path / "line.toml"
    f.write_text(
        '[[bins]]\nbin = "paper"\nx = 0.82\ny = -0.22\n'
        '[[bins]]\nbin = "plastic"\nx = -0.82\ny = -0.22\n'
    )
    cfg = RunConfig(layout_file=str(f), belt_speed=0.15)
    cfg.validate()
    layout = cfg.layout()
    assert [(b.bin, b.x, b.y) for b in layout.bins] == [("paper", 0.82, -0.22),
                                                        ("plastic", -0.82, -0.22)]  # fmt: skip
    assert layout.belt_speed == 0.15
    st = stations.build("conveyor", layout, seed=0)
    assert {b.name for b in st.scene.bins} == {"bin_paper", "bin_plastic", "bin_passed"}

    f.write_text("belt_speed = 0.3\n")
    with pytest.raises(ConfigError, match="line.toml: belt_speed"):
        RunConfig(layout_file=str(f)).validate()
    f.write_text('[[bins]]\nbin = "paper"\nx = 9.0\ny = 0.0\n')
    with pytest.raises(ConfigError, match=r"bins\[0\]"):
        RunConfig(layout_file=str(f)).validate()


def test_after_an_arc_throw_the_next_pick_takes_over_the_braking_arm():
    # The arm is not brought to rest after the release: the look, its latency and the move to
    # the next item start while it still brakes from the throw.
    import numpy as np

    from wastesort.runs.conveyor import ConveyorRun
    from wastesort.runs.report import STATE_OF_EVENT

    r = ConveyorRun(RunConfig(throw="arc", masks="truth", seed=3), None, None)
    speed = {}
    r.st.watchers.append(
        lambda: speed.__setitem__(round(r.d.time, 3), np.abs(r.st.drive.state.qd(r.d)).max())
    )
    now = r.estimate_belt_speed()
    while r.stats["released"] < 1 and r.d.time < r.t0 + 30.0:
        now = r.step(now)
    now = r.step(now)  # the step after the release: its first move is the reach for the next item
    res = r.finish(0.0)
    ev = [e for e in res.events if e["event"] in STATE_OF_EVENT and "landed_in" not in e]
    after = [b for a, b in zip(ev, ev[1:]) if a["event"] == "released" and b["event"] == "reach"]
    assert r.stats["released"] >= 1 and after
    for e in after:
        assert speed[round(e["t"], 3)] > 0.3  # rad/s: still braking as the next move begins
    assert res.summary["landed_correct"] >= 1  # and the throw, cut short of its stop, still landed
