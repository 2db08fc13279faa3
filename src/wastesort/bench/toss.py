"""Toss benchmark: pick one item off the stopped belt, throw it at a bin, see where it lands.

Each trial: a new seeded conveyor with a single item under the arm, perceived with the
simulator's masks, picked with the 2D centre grasp (so that the toss, not the grasp, is what is
measured; a grasp that fails is counted apart), then thrown at a bin by the best feasible
move_L toss for that bin, with or without the learned residual. A toss is correct when the item
comes to rest in the bin it was thrown at; an item the pads no longer hold when the open command
goes out was dropped on the way, counted apart from the tosses. Rows also carry what the release
really was, from which the release noise of the ballistic model is measured.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wastesort.errors import ConfigError
from wastesort.grasp.hand import robotiq_2f85
from wastesort.runs.conveyor import THROWS
from wastesort.runs.ledger import median
from wastesort.runs.settings import check_grip
from wastesort.skills.arc_throw import arc_toss, arcs_for
from wastesort.skills.pick import pick
from wastesort.skills.throw import bin_target, toss, toss_limits, tosses_for
from wastesort.tasks import Task, Where, run_tasks, settings_of, succeeded
from wastesort.toss.ballistics import ReleaseNoise, hit_probability
from wastesort.toss.release import plan_release
from wastesort.toss.residual import TossResidual, flight_ratio, load_residual

from .grasp import GraspBench, held, plan_for, scene, wilson95


@dataclass(frozen=True)
class TossBench:
    trials: int = 30
    seed: int = 5000
    residual: bool = True  # correct each kind's speed by the shipped table
    grip_n: float = 15.0  # a throw needs a firmer grip than GarbageNet's 3 N lift
    throw: str = "line"  # line: the conveyor paper's move_L; arc: let go at a joint move's end

    def validate(self) -> None:
        if self.throw not in THROWS:
            raise ConfigError("throw", f"unknown {self.throw!r}; known: {', '.join(THROWS)}")
        if self.trials < 1:
            raise ConfigError("trials", f"must be >= 1, got {self.trials}")
        check_grip("grip", self.grip_n, "2f85")


def trial(cfg: TossBench, index: int, residual: TossResidual) -> dict:
    g = GraspBench("center", "conveyor", seed=cfg.seed)
    s = scene(g, index, None, items=1)
    row: dict = {"trial": index, "kind": None, "thrown": False}
    if s.target is None or s.item < 0:
        return row | {"reason": "nothing seen"}
    st, sc = s.station, s.station.scene
    row["kind"] = kind = sc.items[s.item].kind
    grasp = plan_for(g, s).best
    if grasp is None:
        return row | {"reason": "no grasp"}
    if not held(s, pick(st, grasp, robotiq_2f85(), cfg.grip_n, hold_s=0.3)):
        return row | {"reason": "grasp failed"}
    site = sc.bins[index % 3]  # round the three sorting bins: every kind is thrown at each
    target = bin_target(st, site)
    limits = toss_limits(st)
    flies, rim_z = residual.ratio(kind), float(target.p_W[2])
    if cfg.throw == "arc":
        out, plan = arc_toss(st, s.item, arcs_for(st, target, flies), rim_z, limits)
    else:
        out, plan = toss(st, s.item, tosses_for(st, target, flies), rim_z, limits=limits)
    if plan is None:
        return row | {"reason": out.reason}
    if not out.held_at_open:  # lost on the way to the release: a drop, not a toss that missed
        return row | {"reason": "dropped before the release", "dropped": True}
    row |= {"thrown": True, "bin": site.name, "landed_in": out.bin, "correct": out.bin == site.name,
            "theta_deg": round(float(np.degrees(plan.theta)), 2), "speed": round(plan.speed, 4),
            "hit_probability": plan.hit_probability, "arm_s": round(out.arm_s, 3)}  # fmt: skip
    if out.v_release_W is not None:
        v_rel = out.v_release_W
        row["release_speed"] = round(float(np.linalg.norm(v_rel)), 4)
        row["release_elevation_deg"] = round(
            float(np.degrees(np.arcsin(v_rel[2] / np.linalg.norm(v_rel)))), 3
        )
        heading_err = np.arctan2(v_rel[1], v_rel[0]) - np.arctan2(plan.u_W[1], plan.u_W[0])
        row["heading_error_deg"] = round(
            float(np.degrees((heading_err + np.pi) % (2 * np.pi) - np.pi)), 3
        )
        row["release_delay_s"] = round(float(out.t_release), 4)
    if out.p_land_W is not None:
        row["landing_error_m"] = [round(float(x), 4) for x in (out.p_land_W - target.p_W)[:2]]
        ratio = flight_ratio(plan.p_release_W, plan.theta, plan.speed, out.p_land_W)
        row["ratio"] = None if ratio is None else round(ratio, 5)
    return row


def _robust_std(x: np.ndarray) -> float:
    """σ from the median absolute deviation: a throw whose item swung in the pads should not
    set the noise of all the others."""
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def release_noise(rows: list[dict]) -> dict:
    """One standard deviation of each release error, measured robustly (ReleaseNoise's fields)."""
    r = [x for x in rows if "release_speed" in x]
    if len(r) < 2:
        return {}
    speed = np.array([x["release_speed"] / x["speed"] - 1 for x in r])
    elev = np.array([x["release_elevation_deg"] - x["theta_deg"] for x in r])
    head = np.array([x["heading_error_deg"] for x in r])
    delay = np.array([x["release_delay_s"] for x in r])
    return {
        "speed_frac": round(_robust_std(speed), 4),
        "speed_bias": round(float(np.median(speed)), 4),
        "elevation_deg": round(_robust_std(elev), 3),
        "heading_deg": round(_robust_std(head), 3),
        "timing_s": round(_robust_std(delay), 4),
        "delay_s_median": round(float(np.median(delay)), 4),
    }


def run(cfg: TossBench, progress=None, where: Where = Where(), out: Path | None = None) -> dict:
    cfg.validate()
    residual = load_residual() if cfg.residual else TossResidual()
    tasks = [Task({"trial": i}, cfg.seed, trial, (cfg, i, residual)) for i in range(cfg.trials)]
    every = run_tasks(tasks, where, out, settings_of(cfg, "trials"), progress)
    rows = succeeded(every)
    thrown = [r for r in rows if r["thrown"]]
    ok = sum(r["correct"] for r in thrown)
    errors = [np.hypot(*r["landing_error_m"]) for r in thrown if "landing_error_m" in r]
    by_kind: dict[str, list[int]] = {}
    for r in thrown:
        by_kind.setdefault(r["kind"], []).append(int(r["correct"]))
    reasons: dict[str, int] = {}
    for r in rows:
        if not r["thrown"]:
            reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    return {
        "trials": len(rows),
        "seed": cfg.seed,
        "residual": cfg.residual,
        "throw": cfg.throw,
        "thrown": len(thrown),
        "dropped": sum(bool(r.get("dropped")) for r in rows),
        "toss_accuracy": round(ok / len(thrown), 4) if thrown else None,
        "toss_accuracy_ci95": list(wilson95(ok, len(thrown))),
        "landing_error_m_median": median(errors),
        "landing_error_m_p95": round(float(np.percentile(errors, 95)), 4) if errors else None,
        "arm_s_median": round(float(np.median([r["arm_s"] for r in thrown])), 3)
        if thrown
        else None,
        "theta_deg_median": round(float(np.median([r["theta_deg"] for r in thrown])), 1)
        if thrown
        else None,
        "release_noise": release_noise(thrown),
        "accuracy_by_kind": {k: round(sum(v) / len(v), 3) for k, v in sorted(by_kind.items())},
        "not_thrown": reasons,
    }


def theta_sweep(noises: dict[str, ReleaseNoise], bin_index: int = 1, seed: int = 0) -> dict:
    """The conveyor paper's Fig. 8 for our station: for each elevation θ, the chance of landing
    in the bin under each release noise, from the best start on the grid — once over every line
    (ballistics alone, as the paper computed it) and once over the lines the UR5e can follow
    within its joint limits."""
    from wastesort import stations
    from wastesort.skills.throw import TossGrid, can_follow, toss_starts
    from wastesort.world.config_file import station_layout

    st = stations.build("conveyor", station_layout("conveyor"), seed)
    target = bin_target(st, st.scene.bins[bin_index])
    limits, grid = toss_limits(st), TossGrid()
    starts = toss_starts(st, target, grid)
    curves = {name: {"any_line": [], "ur5e": []} for name in noises}
    for deg in grid.theta_deg:
        plans = [plan_release(p, target, np.radians(deg), limits, ReleaseNoise()) for p in starts]
        plans = [p for p in plans if p is not None]
        feasible = [can_follow(st, p, limits) for p in plans]
        for name, noise in noises.items():
            hits = [
                hit_probability(p.p_release_W, p.v_release_W, target.p_W, target.yaw,
                                target.half_opening, noise)
                for p in plans
            ]  # fmt: skip
            curves[name]["any_line"].append(max(hits, default=0.0))
            curves[name]["ur5e"].append(
                max((h for h, ok in zip(hits, feasible) if ok), default=0.0)
            )
    best = {
        name: {k: float(grid.theta_deg[int(np.argmax(v))]) for k, v in c.items()}
        for name, c in curves.items()
    }
    return {"bin": st.scene.bins[bin_index].name, "theta_deg": list(grid.theta_deg),
            "curves": curves, "best_theta_deg": best}  # fmt: skip
