"""What a run reports, whichever station it ran on: its summary (rates per simulated hour), the
median pick and release times and the time budget from its event log, the sorting bins for the
landing plot, and the files `--out` writes."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wastesort import atomic

from .ledger import Ledger, fraction, rate_per_hour


@dataclass
class RunResult:
    summary: dict
    events: list[dict]
    lots: list[dict]
    bins: list[dict]  # the sorting bins: name, centre, size, yaw, for the landing plot
    map: dict | None = None  # a mobile robot's room, obstacles and path driven, for its map


def cycle_times(events: list[dict]) -> dict:
    """Median seconds of a pick (reach → held or missed) and of a release (held → released,
    the toss or the place), from the event log."""

    def after(i: int, names: tuple[str, ...]):
        return next((e for e in events[i + 1 :] if e["event"] in names), None)

    pick, release = [], []
    for i, e in enumerate(events):
        if e["event"] == "reach":
            end = after(i, ("grasped", "grasp_failed"))
            if end:
                pick.append(end["t"] - e["t"])
        elif e["event"] == "grasped":
            end = after(i, ("released", "dropped"))
            if end and end["event"] == "released":
                release.append(end["t"] - e["t"])
    med = lambda x: round(float(np.median(x)), 3) if x else None  # noqa: E731
    return {"pick_s_median": med(pick), "release_s_median": med(release)}


# Each state of the run's state machine, by the event that enters it: the budget charges the
# time from that event to the next one to it. Other events (what the ledger sees of the items,
# a grasp that held a neighbour) happen within a state and change none.
STATE_OF_EVENT = {
    "belt_speed": "look",  # the look after the belt's measure, its latency, the choice
    "released": "look",  # the look after a release (the arm away from the belt)
    "dropped": "look",
    "wait": "wait",  # for the chosen item to ride into the pick window
    "idle": "idle",  # nothing the arm can meet: stand aside, look again
    "reach": "to_item",  # the joint move to meet it, the descent
    "close": "close_and_lift",
    "grasped": "to_release",  # to the toss start and along the line, or over the bin
    "place_instead": "to_release",
    "grasp_failed": "after_miss",
}


def time_budget(
    events: list[dict],
    t0: float,
    t_end: float,
    states: dict[str, str] = STATE_OF_EVENT,
    first_state: str = "measure_belt",
) -> dict[str, float]:
    """Simulated seconds spent in each state (`states`: the event that enters it), from the
    event log; they add up to the run's length. Before the first event the run is in
    `first_state` (the conveyor measures its belt's speed); after the last one it lets what is
    in the air come down."""
    # An item's fate (the ledger's, with where it landed) may share a name with the robot's
    # event ("dropped") and is logged when the item comes to rest, not when the state changes.
    marks = sorted((e["t"], states[e["event"]]) for e in events
                   if e["event"] in states and "landed_in" not in e)  # fmt: skip
    if not marks:
        return {first_state: round(t_end - t0, 3)}
    budget = {first_state: marks[0][0] - t0}
    for (t, state), (t_next, _) in zip(marks, marks[1:] + [(t_end, None)]):
        budget[state] = budget.get(state, 0.0) + t_next - t
    return {k: round(v, 3) for k, v in budget.items()}


def summarize(station: str, settings: dict, ledger: Ledger, stats: dict, sim_s: float,
              wall_s: float, demand, extras: dict | None = None) -> dict:  # fmt: skip
    """The summary every run gives: `station`, then the run's `settings` (its configuration as
    it reports it), the books' counts and rates, then `extras` (the station's own), then the
    arm's torque."""
    c = ledger.counts()
    released, in_target = ledger.released_lots(), ledger.landed_in_target()
    landed = c["sorted"] + c["wrong_bin"] + c["missed"]
    return {
        "station": station,
        **settings,
        "sim_seconds": round(sim_s, 2),
        "wall_seconds": round(wall_s, 2),
        "items_fed": len(ledger.lots),
        "items_seen": sum(lot.seen for lot in ledger.lots),
        "grasps_attempted": stats["grasps_attempted"],
        "grasps_succeeded": stats["grasps_succeeded"],
        "released": stats["released"],
        "landed_correct": c["sorted"],
        "landed_wrong": c["wrong_bin"],
        "missed_bins": c["missed"],
        "dropped": stats["dropped"],
        "passed": c["passed"],
        "grasps_per_hour": rate_per_hour(stats["grasps_succeeded"], sim_s),
        "tosses_per_hour": rate_per_hour(stats["released"], sim_s),
        "sorted_per_hour": rate_per_hour(c["sorted"], sim_s),
        "landed_in_target": in_target,
        "toss_accuracy": fraction(in_target, len(released)),
        "sort_accuracy": fraction(c["sorted"], landed),
        "purity_by_bin": ledger.purity_by_bin(),
        "idle_seconds": round(stats["idle_s"], 2),
        **(extras or {}),
        # The arm's torque: the servo's peak |τ| / τ_max per joint, and the seconds it was
        # clipped at τ_max (0 when every plan stayed within the arm's joint torques).
        "torque_peak_ratio": [round(float(x), 3) for x in demand.peak_ratio],
        "torque_clipped_seconds": round(demand.clipped_s, 3),
    }


def run_result(station, ledger: Ledger, events: list[dict], summary: dict, t0: float,
               states: dict[str, str] = STATE_OF_EVENT, first_state: str = "measure_belt",
               ) -> RunResult:  # fmt: skip
    """The run's result: `summary` with the pick and release medians and the time budget from
    `events`, the books' rows and the sorting bins."""
    t_end = float(station.scene.data.time)
    summary = summary | cycle_times(events)
    summary["time_budget_s"] = time_budget(events, t0, t_end, states, first_state)
    return RunResult(summary, events, ledger.rows(), bins_of(station, ledger))


def bins_of(station, ledger: Ledger) -> list[dict]:
    """The sorting bins as they stand: name, centre, size and yaw, for the landing plot."""
    m, d = station.scene.model, station.scene.data
    bins = []
    for b in ledger.sorting_bins:
        body = m.body(b.body).id
        R = d.xmat[body].reshape(3, 3)
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
        bins.append({"name": b.name, "p_W": d.xpos[body].round(4).tolist(), "size": list(b.size),
                     "yaw": yaw})  # fmt: skip
    return bins


def write_outputs(result: RunResult, out_dir: Path, video=None) -> list[Path]:
    """summary.json, lots.jsonl (each item's fate), the two plots, and the MP4 if recorded;
    events.jsonl was written as the run went."""
    from .plots import plot_floor_map, plot_landings, plot_throughput

    out_dir.mkdir(parents=True, exist_ok=True)
    files = [out_dir / "summary.json", out_dir / "lots.jsonl"]
    # Whole or not at all: a run killed while writing leaves no half file (`atomic`).
    atomic.write_text(files[0], json.dumps(result.summary, indent=1) + "\n")
    atomic.write_text(files[1], "".join(json.dumps(row) + "\n" for row in result.lots))
    files.append(plot_throughput(result.events, result.summary["sim_seconds"],
                                 out_dir / "throughput.png"))  # fmt: skip
    if result.bins:
        files.append(plot_landings(result.lots, result.bins, out_dir / "landings.png"))
    if result.map is not None:
        files.append(plot_floor_map(result.map, result.lots, out_dir / "map.png"))
    if video is not None and video.frames:
        files.append(video.write(out_dir / "run.mp4"))
    return files
