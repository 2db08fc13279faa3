"""Episodes of a station's closed loop as tasks (`wastesort.tasks`): `wastesort bench run`.

Each episode is one `wastesort run` with its own seed (the bench's seed plus its index) and
placement; its summary is appended to the results file as it finishes, so an interrupted bench
resumes where it stopped when rerun with the same arguments. The aggregate gives each measure's
mean over episodes with a 95 % interval (Student's t), per placement, and the toss/place ratio
of items sorted per hour.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import stats

from wastesort.errors import ConfigError
from wastesort.lock import installed_lock
from wastesort.perceive.tracking import fit_offset
from wastesort.runs import conveyor, floor, pedestals
from wastesort.runs.conveyor import RunConfig, run
from wastesort.runs.ledger import fraction
from wastesort.runs.settings import check_choices
from wastesort.tasks import Task, Where, run_tasks, settings_of, stack_versions, succeeded

from .grasp import wilson95

MEASURES = ("sorted_per_hour", "tosses_per_hour", "grasps_per_hour", "toss_accuracy",
            "sort_accuracy", "wall_seconds")  # fmt: skip


# The floor robot's own measures, besides the books' rates.
FLOOR_MEASURES = ("collection_rate", "grasp_success_first_try", "grasp_success_with_retries",
                  "grasp_success",
                  "items_per_hour", "coverage", "distance_driven_m",
                  "ee_error_mm_median_at_grasp", "base_share_reach_phase1",
                  "base_share_reach_phase2")  # fmt: skip


# Each station's run configuration, by the name the command line gives it.
RUN_CONFIGS = {"conveyor": RunConfig, "pedestals": pedestals.PedestalsRunConfig,
               "floor": floor.FloorRunConfig}  # fmt: skip


def run_config(station: str, **fields):
    """A station's run configuration: its defaults, but for `fields`."""
    check_choices((("station", station, tuple(RUN_CONFIGS)),))
    return RUN_CONFIGS[station](**fields)


def _loop(cfg):
    """The closed loop a run's configuration is for: its module (with `run` and `PLACEMENTS`)."""
    if isinstance(cfg, floor.FloorRunConfig):
        return floor
    return pedestals if isinstance(cfg, pedestals.PedestalsRunConfig) else conveyor


@dataclass(frozen=True)
class EpisodeBench:
    episodes: int = 4
    seed: int = 7000
    placements: tuple[str, ...] = ("toss", "place")
    run: RunConfig | pedestals.PedestalsRunConfig | floor.FloorRunConfig = RunConfig()

    def validate(self) -> None:
        if self.episodes < 1:
            raise ConfigError("episodes", f"must be >= 1, got {self.episodes}")
        known = _loop(self.run).PLACEMENTS
        for p in self.placements:
            if p not in known:
                raise ConfigError("placement", f"unknown {p!r}; known: {', '.join(known)}")
        self.run.validate()


def settings(bench: EpisodeBench) -> dict:
    """What makes two benches' episodes the same, as it is written in each row (the VLM's
    settings left out: the bench runs without one), with the stack's versions."""
    mine = settings_of(bench.run, "placement", "seed", "vlm") | {"bench_seed": bench.seed}
    return json.loads(json.dumps(mine))


def one_episode(cfg, episode: int, model: Path | None) -> dict:
    """One run of `cfg`'s closed loop: its summary, with its episode number."""
    return {"episode": episode} | _loop(cfg).run(cfg, model).summary


def run_episodes(
    bench: EpisodeBench, out: Path, model: Path | None, where: Where = Where(), progress=None
) -> dict:
    bench.validate()
    tasks = [Task({"episode": i, "placement": p}, bench.seed + i, one_episode,
                  (replace(bench.run, placement=p, seed=bench.seed + i), i, model))
             for i in range(bench.episodes) for p in bench.placements]  # fmt: skip
    rows = run_tasks(tasks, where, out, settings(bench), progress)
    return aggregate(rows, bench)


def mean_ci95(values: list[float]) -> dict:
    x = np.array([v for v in values if v is not None], float)
    if len(x) == 0:
        return {"mean": None, "ci95": None, "n": 0}
    m = float(x.mean())
    if len(x) < 2:
        return {"mean": round(m, 4), "ci95": None, "n": 1}
    half = float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)))
    return {"mean": round(m, 4), "ci95": [round(m - half, 4), round(m + half, 4)], "n": len(x)}


def aggregate(rows: list[dict], bench: EpisodeBench) -> dict:
    cfg = bench.run
    failed = [r for r in rows if r.get("failed")]
    rows = succeeded(rows)
    out: dict = {"station": _loop(cfg).__name__.rsplit(".", 1)[-1], "episodes": bench.episodes,
                 "seed": bench.seed, "minutes": cfg.minutes, "items": cfg.items,
                 "masks": cfg.masks, "classifier": cfg.classifier,
                 "throw": getattr(cfg, "throw", None),
                 "belt_speed": getattr(cfg, "belt_speed", None),
                 "feed_rate": getattr(cfg, "feed_rate", None),
                 "versions": stack_versions(), "lock": installed_lock(),
                 "failed": [{k: r[k] for k in ("episode", "placement", "seed", "error")}
                            for r in failed]}  # fmt: skip
    for p in bench.placements:
        mine = [r for r in rows if r["placement"] == p]
        out[p] = {k: mean_ci95([r[k] for r in mine]) for k in MEASURES}
        for k in ("released", "landed_in_target", "landed_correct", "landed_wrong", "missed_bins",
                  "dropped", "passed", "grasps_attempted", "grasps_succeeded"):  # fmt: skip
            out[p][k] = int(sum(r[k] for r in mine))
        # Where the time goes, per grasp tried: simulated seconds in each state, pooled.
        budget: dict[str, float] = {}
        for r in mine:
            for state, sec in r.get("time_budget_s", {}).items():
                budget[state] = budget.get(state, 0.0) + sec
        tried = out[p]["grasps_attempted"]
        out[p]["seconds_per_grasp_by_state"] = (
            {k: round(v / tried, 3) for k, v in budget.items()} if tried else None
        )
        # The arm's torque over all episodes: the highest demand, the time beyond the limits.
        peaks = [r["torque_peak_ratio"] for r in mine if "torque_peak_ratio" in r]
        if peaks:
            out[p]["torque_peak_ratio"] = np.max(peaks, axis=0).round(3).tolist()
            clipped = sum(r["torque_clipped_seconds"] for r in mine)
            out[p]["torque_clipped_seconds"] = round(clipped, 3)
        # Pooled over episodes, with the Wilson interval: accuracy is a rate over items.
        hit, n = out[p]["landed_in_target"], out[p]["released"]
        right = out[p]["landed_correct"]
        landed = right + out[p]["landed_wrong"] + out[p]["missed_bins"]
        for name, k, of in (("toss_accuracy", hit, n), ("sort_accuracy", right, landed)):
            out[p][f"{name}_pooled"] = fraction(k, of)
            out[p][f"{name}_pooled_ci95"] = list(wilson95(k, of))
        # The pedestals' and the floor's own counts.
        for k in ("items_total", "unstable_after_release", "collisions", "first_tries",
                  "first_tries_held", "held_within_retries", "invariant_violations"):  # fmt: skip
            if mine and k in mine[0]:
                out[p][k] = int(sum(r[k] for r in mine))
        if mine and "invariants" in mine[0]:  # each invariant's violations over the episodes
            out[p]["invariants"] = {name: int(sum(r["invariants"][name] for r in mine))
                                    for name in mine[0]["invariants"]}  # fmt: skip
        if isinstance(cfg, floor.FloorRunConfig):
            out[p] |= {k: mean_ci95([r[k] for r in mine]) for k in FLOOR_MEASURES}
            for name, k, of in (("collection_rate", right, out[p]["items_total"]),
                                ("grasp_success_first_try", out[p]["first_tries_held"],
                                 out[p]["first_tries"]),
                                ("grasp_success_with_retries", out[p]["held_within_retries"],
                                 out[p]["first_tries"]),
                                ("grasp_success", out[p]["grasps_succeeded"],
                                 out[p]["grasps_attempted"])):  # fmt: skip
                out[p][f"{name}_pooled"] = fraction(k, of)
                out[p][f"{name}_pooled_ci95"] = list(wilson95(k, of))
    if "toss" in out and "place" in out:
        t, pl = out["toss"]["sorted_per_hour"]["mean"], out["place"]["sorted_per_hour"]["mean"]
        out["toss_over_place"] = round(t / pl, 3) if t is not None and pl else None
    return out


def _aims(cfg: RunConfig) -> dict:
    return {"aims": [e for e in run(cfg).events if e["event"] == "close" and "aim_error_m" in e]}


def offset_study(
    speeds: tuple[float, ...], minutes: float, seed: int, where: Where = Where(), progress=None
) -> dict:
    """The paper's grasp offset against the intercept. One episode per belt speed (the
    simulator's masks); at every close command the item's true along-belt move since it was
    seen is the offset a fixed-offset method would have had to apply. `fit_offset` fits the
    paper's polynomial in belt speed to those (in sample, which flatters it); its residual is how
    far that method would aim off, against the intercept's own aim error on the same picks."""
    if not speeds:
        raise ConfigError("speeds", "give at least one belt speed")
    tasks = [Task({"speed": k}, seed + k, _aims,
                  (RunConfig(belt_speed=v, minutes=minutes, masks="truth", seed=seed + k),))
             for k, v in enumerate(speeds)]  # fmt: skip
    aims = [a for r in succeeded(run_tasks(tasks, where, progress=progress)) for a in r["aims"]]
    aims = [a for a in aims if a["belt_speed"] > 0]
    if len(aims) < 5:
        raise ConfigError("minutes", f"only {len(aims)} grasps to fit on; run longer")
    v = np.array([a["belt_speed"] for a in aims])
    off = np.array([a["needed_offset_m"] for a in aims])
    err = np.abs([a["aim_error_m"] for a in aims])
    try:
        fit = fit_offset(v, off)
        resid = np.abs(off - np.array([fit(x) for x in v]))
        fitted = {"degree": fit.degree, "coefficients": [round(c, 5) for c in fit.coefficients],
                  "adjusted_r2": round(fit.adjusted_r2, 4)}  # fmt: skip
    except ValueError as e:  # too few distinct points for a cubic and a quadratic
        raise ConfigError("speeds", str(e)) from None
    return {
        "speeds": list(speeds),
        "grasps": len(aims),
        "offset_fit": fitted,
        "offset_aim_error_m_median": round(float(np.median(resid)), 4),
        "offset_aim_error_m_p95": round(float(np.percentile(resid, 95)), 4),
        "intercept_aim_error_m_median": round(float(np.median(err)), 4),
        "intercept_aim_error_m_p95": round(float(np.percentile(err, 95)), 4),
        "lead_s_range": [
            round(float(min(a["lead_s"] for a in aims)), 2),
            round(float(max(a["lead_s"] for a in aims)), 2),
        ],  # fmt: skip
    }
