"""The fault table (`wastesort bench faults`): a station's episodes under each fault at three
rates, beside the same seeds without faults.

Each cell is one fault at one rate over the same episodes (seed + i) as the fault-free row, so
the cell's items sorted an hour are compared seed by seed: `kept` is the mean over episodes of
the cell's rate over the fault-free rate. Accuracy is pooled over the cell's items with its
Wilson interval. A cell completes when none of its episodes failed and none broke an invariant.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from wastesort.errors import ConfigError
from wastesort.runs.faults import KINDS, FaultRate, check_faults
from wastesort.runs.ledger import fraction
from wastesort.tasks import Task, Where, run_tasks, settings_of, succeeded

from .episodes import mean_ci95, one_episode
from .grasp import wilson95

# Three rates a fault, the lowest the 5 % where the rate is a share or a chance.
RATES = {
    "camera_dropout": (0.05, 0.2, 0.5),
    "depth_holes": (0.05, 0.2, 0.5),
    "depth_noise": (2.0, 5.0, 10.0),  # mm
    "detector_miss": (0.05, 0.2, 0.5),
    "mislabel": (0.05, 0.2, 0.5),
    "vlm_timeout": (0.05, 0.2, 0.5),
    "vlm_garbage": (0.05, 0.2, 0.5),
    "slippery": (0.05, 0.2, 0.5),
    "heavy": (0.05, 0.2, 0.5),
    "belt_jump": (0.05, 0.1, 0.2),  # a second: a jump every 20, 10, 5 s
    "base_push": (0.05, 0.1, 0.2),
}
# The bar at the lowest rate, on the conveyor.
KEPT_AT_LEAST, ACCURACY_AT_LEAST = 0.90, 0.95
NONE = "none"  # the fault-free row's fault


@dataclass(frozen=True)
class FaultBench:
    run: object  # a run config: RunConfig | PedestalsRunConfig | FloorRunConfig
    station: str = "conveyor"
    episodes: int = 3
    seed: int = 7000
    faults: tuple[str, ...] = ()  # every one the station takes if empty

    def cells(self) -> list[FaultRate]:
        names = self.faults or tuple(
            n for n, k in KINDS.items() if self.station in k.stations and k.classifier is None
        )
        return [FaultRate(n, r) for n in names for r in RATES[n]]

    def validate(self) -> None:
        if self.episodes < 1:
            raise ConfigError("episodes", f"must be >= 1, got {self.episodes}")
        for name in self.faults:
            if name not in KINDS:
                raise ConfigError("fault", f"unknown {name!r}; known: {', '.join(KINDS)}")
        check_faults(tuple(FaultRate(n, RATES[n][0]) for n in self.faults), self.station,
                     self.run.classifier)  # fmt: skip
        self.run.validate()


def fault_table(bench: FaultBench, out: Path, model: Path | None, where: Where = Where(),
                progress=None) -> dict:  # fmt: skip
    bench.validate()
    cells = [None, *bench.cells()]
    tasks = [Task({"fault": NONE if c is None else c.name, "rate": 0.0 if c is None else c.rate,
                   "episode": i}, bench.seed + i, one_episode,
                  (replace(bench.run, seed=bench.seed + i, faults=() if c is None else (c,)),
                   i, model))
             for c in cells for i in range(bench.episodes)]  # fmt: skip
    mine = settings_of(bench.run, "seed", "vlm", "faults") | {"bench_seed": bench.seed}
    rows = run_tasks(tasks, where, out, json.loads(json.dumps(mine)), progress)
    return table(rows, bench)


def _cell(rows: list[dict], clean: dict[int, float], episodes: int) -> dict:
    ok = succeeded(rows)
    right = sum(r["landed_correct"] for r in ok)
    landed = right + sum(r["landed_wrong"] + r["missed_bins"] for r in ok)
    ratios = [r["sorted_per_hour"] / clean[r["episode"]] for r in ok
              if clean.get(r["episode"])]  # fmt: skip
    out = {
        "episodes": len(ok),
        "failed": len(rows) - len(ok),
        "sorted_per_hour": mean_ci95([r["sorted_per_hour"] for r in ok])["mean"],
        "kept": round(float(np.mean(ratios)), 4) if ratios else None,
        "sort_accuracy": fraction(right, landed),
        "sort_accuracy_ci95": list(wilson95(right, landed)),
        "invariant_violations": int(sum(r["invariant_violations"] for r in ok)),
    }
    out["completed"] = out["failed"] == 0 and out["invariant_violations"] == 0 and \
        len(ok) == episodes
    injected: dict[str, int] = {}
    for r in ok:
        for row in r.get("faults", {}).values():
            for k, v in row.items():
                if isinstance(v, int) and not isinstance(v, bool):
                    injected[k] = injected.get(k, 0) + v
    return out | ({"counts": injected} if injected else {})


def table(rows: list[dict], bench: FaultBench) -> dict:
    clean_rows = [r for r in rows if r["fault"] == NONE]
    clean = {r["episode"]: r["sorted_per_hour"] for r in succeeded(clean_rows)}
    out = {"station": bench.station, "episodes": bench.episodes, "seed": bench.seed,
           "minutes": bench.run.minutes, "none": _cell(clean_rows, clean, bench.episodes),
           "cells": []}  # fmt: skip
    for c in bench.cells():
        mine = [r for r in rows if r["fault"] == c.name and r["rate"] == c.rate]
        out["cells"].append({"fault": c.name, "rate": c.rate, "rate_is": KINDS[c.name].rate_is}
                            | _cell(mine, clean, bench.episodes))  # fmt: skip
    lowest = [cell for cell in out["cells"] if cell["rate"] == RATES[cell["fault"]][0]]
    out["all_completed"] = all(cell["completed"] for cell in out["cells"])
    out["lowest_rate_met"] = {
        cell["fault"]: bool(cell["kept"] is not None and cell["kept"] >= KEPT_AT_LEAST
                            and (cell["sort_accuracy"] or 0) >= ACCURACY_AT_LEAST)
        for cell in lowest
    }  # fmt: skip
    return out
