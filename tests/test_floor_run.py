"""The floor station's closed loop (GarbageNet): explore, detect, reach, grasp, trash."""

import json

import pytest

from test_cli import wastesort
from test_run import decisions_seen_and_blind
from wastesort.runs.floor import STATE_OF_EVENT, FloorRunConfig, run

KEYS = [
    "station",
    "seed",
    "classifier",
    "masks",
    "sim_seconds",
    "wall_seconds",
    "items_total",
    "items_seen",
    "items_collected",
    "landed_correct",
    "landed_wrong",
    "missed_bins",
    "dropped",
    "collection_rate",
    "sort_accuracy",
    "grasps_attempted",
    "grasp_success_first_try",
    "grasp_success",
    "grasp_success_with_retries",
    "items_per_hour",
    "coverage",
    "distance_driven_m",
    "collisions",
    "ee_error_mm_median_at_grasp",
    "base_share_reach_phase1",
    "base_share_reach_phase2",
    "time_budget_s",
]


@pytest.fixture(scope="module")
def small_room():
    cfg = FloorRunConfig(seed=3, minutes=2.5, masks="truth", classifier="oracle",
                         layout_changes={"items": 3})  # fmt: skip
    return run(cfg)


def test_the_robot_explores_picks_and_trashes_with_every_state_logged(small_room):
    s, events = small_room.summary, small_room.events
    assert all(k in s for k in KEYS)
    names = [e["event"] for e in events]
    assert names[0] == "explore"
    for state in STATE_OF_EVENT:
        assert state in names
    assert s["landed_correct"] >= 1 and s["landed_wrong"] == 0
    assert s["landed_correct"] <= s["grasps_succeeded"] <= s["grasps_attempted"]
    # Items held within their retries: at least those held at once, at most one a grasp held.
    assert s["first_tries_held"] <= s["held_within_retries"] <= s["grasps_succeeded"]
    assert s["held_within_retries"] <= s["first_tries"]
    assert s["grasp_success_with_retries"] >= s["grasp_success_first_try"]
    assert s["collisions"] == 0 and s["coverage"] > 0.5 and s["distance_driven_m"] > 1.0
    assert s["ee_error_mm_median_at_grasp"] < 10.0
    assert s["invariant_violations"] == 0, s["invariants"]
    assert sum(s["time_budget_s"].values()) == pytest.approx(s["sim_seconds"], abs=0.05)
    # Every lot in a bin is in the one on the robot's back its material goes to.
    for lot in small_room.lots:
        if lot["fate"] == "sorted":
            assert lot["landed_in"] == f"bin_{lot['bin']}"


def test_the_floor_run_writes_its_map(small_room, tmp_path):
    from wastesort.runs.report import write_outputs

    files = write_outputs(small_room, tmp_path)
    assert (tmp_path / "map.png") in files and (tmp_path / "map.png").stat().st_size > 10_000


def test_an_obstacle_on_the_robots_start_gets_one_line_and_exit_2(tmp_path):
    cfg = tmp_path / "room.toml"
    cfg.write_text("obstacles = [[0.3, 0.0, 0.4, 0.4, 0.5]]\n")
    p = wastesort("run", "--station", "floor", "--minutes", "0.1", "--config", str(cfg))
    assert p.returncode == 2
    assert "obstacles[0]" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_the_floor_robot_decides_the_same_with_the_simulators_truth_hidden(monkeypatch):
    """Which body the pads hold and which item a mask shows are the books' alone: with both cut
    off, the robot explores, reaches and grasps at exactly the same times."""
    acts = ("explore", "garbage_detected", "garbage_reach", "garbage_grasp", "lifted",
            "garbage_trash", "skip")  # fmt: skip
    cfg = FloorRunConfig(seed=4, minutes=0.6, masks="truth", classifier="oracle",
                         layout_changes={"items": 1})  # fmt: skip
    decisions = decisions_seen_and_blind(run, cfg, acts, monkeypatch)
    assert decisions[0] == decisions[1]
    assert any(e == "garbage_grasp" for e, _ in decisions[0])


def test_bench_run_takes_the_floor(tmp_path):
    out = tmp_path / "floor.jsonl"
    args = ["bench", "run", "--station", "floor", "--episodes", "1", "--minutes", "0.2",
            "--masks", "truth", "--classifier", "oracle", "--out", str(out), "--json"]  # fmt: skip
    p = wastesort(*args)
    assert p.returncode == 0, p.stderr
    agg = json.loads(p.stdout)
    assert agg["station"] == "floor" and agg["trash"]["items_total"] == 10
    assert "collection_rate_pooled" in agg["trash"] and "coverage" in agg["trash"]
    trash = agg["trash"]  # the episodes' invariants, pooled
    assert trash["invariant_violations"] == sum(trash["invariants"].values())


def test_tried_out_items_get_another_round_and_phantoms_are_not_learnt():
    import numpy as np

    from wastesort.runs.floor import LOST_AT_MOST, MAX_TRIES, ROUNDS, FloorRun, Remembered

    r = FloorRun(FloorRunConfig(seed=3, masks="truth", classifier="oracle",
                                layout_changes={"items": 2}), None, None)  # fmt: skip
    k = Remembered(np.array([1.0, 1.0, 0.03]), "paper", tries=MAX_TRIES)
    r.known = [k]
    r._give_up_if_tried(k)
    assert r.next_item() is None and r.another_round()
    assert r.next_item() is k and k.tries == 0 and k.rounds == 1
    k.tries = MAX_TRIES
    r._give_up_if_tried(k)
    assert k.given_up == f"{MAX_TRIES * ROUNDS} grasps failed"
    assert ROUNDS == 2 and not r.another_round() and r.next_item() is None
    # A phantom: lost, learnt again from the next look, lost again, then never learnt.
    for _ in range(LOST_AT_MOST):
        ghost = Remembered(np.array([-1.0, 2.0, 0.2]), "plastic")
        r.known.append(ghost)
        r.forget(ghost)
    assert ghost not in r.known and r._times_lost(np.array([-1.05, 2.0, 0.0])) == LOST_AT_MOST
    # The robot's own hand in the head camera's view is no item on the floor.
    from types import SimpleNamespace as Obj

    can, hand = Obj(p_WO=np.array([2.0, 0.0, 0.03])), Obj(p_WO=np.array([2.5, 0.0, 0.64]))
    assert r._on_floor(Obj(objects=[can, hand])) == [can]
    r.eyes.close()
