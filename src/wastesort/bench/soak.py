"""A soak: many short episodes of one station's closed loop in one process, one after another, so
that whatever an episode leaves behind piles up as it would in a long-lived worker:
`wastesort bench soak`.

Each episode is `bench run`'s (`one_episode`) with its own seed (the soak's seed plus its index),
run by the task runner here, in this process (`Where()`), not on a Dask worker: the worker's
nanny restarts it at 95 % of its memory limit, which would end the very growth a soak is to
see, and the worker's own buffers would move its memory. An exception in an episode is that
episode's crash, recorded in its row; the soak goes on. After each episode the memory it freed
is released (`release_memory`: the garbage collected, malloc trimmed), as the runner does after
every task here, and the process's resident memory read.

Memory is bounded when the resident memory after the last episode is within `max_growth` of
that after the reference episode, the 20th (half way into a soak of fewer than 40:
`reference_episode`). The first episodes load what stays loaded (robot models, the detector,
MuJoCo's renderer, the allocator's pools), so memory is held to where it stands once that is
done, not to where it started. A slope fitted over the second half says how fast it still grows.

The rows are appended to `--out` as each episode finishes, but a soak does not resume: its
memory figures are one process's, and the rows of an interrupted soak's process would mix
with a new one's. A rerun with the same settings runs every episode again and replaces them.
"""

from __future__ import annotations

import json
import resource
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from wastesort import atomic
from wastesort.errors import ConfigError
from wastesort.runs import floor, pedestals
from wastesort.runs.conveyor import RunConfig
from wastesort.runs.settings import check_choices
from wastesort.tasks import (
    Task,
    Where,
    error_text,
    release_memory,
    run_tasks,
    settings_of,
    stack_versions,
)

from .episodes import RUN_CONFIGS, one_episode, run_config

# Simulated minutes of an episode, per station: short enough for 200 in about half an hour of
# one core, long enough for a pick. The conveyor spends its first 2 s estimating the belt speed,
# then picks an item and tosses it (the run stops only between picks); the pedestals look with
# three cameras and pick one item; the floor robot drives to an item and tries it.
MINUTES = {"conveyor": 0.05, "pedestals": 0.1, "floor": 0.2}
REFERENCE_EPISODE = 20
MAX_GROWTH = 0.10  # of the resident memory after the reference episode
ROW_FIELDS = ("invariant_violations", "invariants", "grasps_attempted", "wall_seconds")


def soak_config(station: str, placement: str | None, minutes: float | None, masks: str):
    """A station's run configuration for a soak: its own defaults, but the episode's length,
    placement (the station's first by default) and masks."""
    check_choices((("station", station, tuple(RUN_CONFIGS)),))
    cfg = run_config(station, minutes=MINUTES[station] if minutes is None else minutes,
                     masks=masks)
    return cfg if placement is None else replace(cfg, placement=placement)


@dataclass(frozen=True)
class SoakBench:
    episodes: int = 200
    seed: int = 7000
    run: RunConfig | pedestals.PedestalsRunConfig | floor.FloorRunConfig = RunConfig(
        minutes=MINUTES["conveyor"])
    max_growth: float = MAX_GROWTH

    def validate(self) -> None:
        if self.episodes < 1:
            raise ConfigError("episodes", f"must be >= 1, got {self.episodes}")
        if not self.max_growth > 0:
            raise ConfigError("max_growth", f"must be > 0, got {self.max_growth}")
        self.run.validate()

    def settings(self) -> dict:
        """What makes two soaks' episodes the same, as each row records it."""
        mine = settings_of(self.run, "seed", "vlm") | {"soak_seed": self.seed}
        return json.loads(json.dumps(mine))


def resident_mb() -> float:
    """This process's resident memory now, MB (Linux's /proc); where there is none, the peak so
    far, which a leak raises as surely."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024  # bytes there, kB elsewhere


def soaked_episode(cfg, episode: int, model: Path | None) -> dict:
    """One episode's row: what it reports, or its crash; then the process's resident memory
    once the memory it freed is released, as the runner releases it after every task here."""
    try:
        summary = one_episode(cfg, episode, model)
        row = {"crashed": False} | {k: summary[k] for k in ROW_FIELDS}
    except Exception as e:  # the episode's fault: its row says so, and the soak goes on
        row = {"crashed": True, "error": error_text(e)}
    release_memory()
    return {"seed": cfg.seed} | row | {"rss_mb": round(resident_mb(), 1)}


def reference_episode(episodes: int) -> int:
    """The episode, counted from 1, whose resident memory the last is held to: the 20th, or in a
    soak of fewer than 40 the one half way (the first, in one of fewer than 4), so that there is
    a second half to hold to it and the first episodes' loading is behind it."""
    return max(1, min(REFERENCE_EPISODE, episodes // 2))


@dataclass(frozen=True)
class MemoryVerdict:
    reference_episode: int  # counted from 1
    rss_mb_reference: float
    rss_mb_end: float
    growth_ratio: float  # end over reference
    slope_mb_per_episode: float | None  # least squares over the second half; None under 2 points
    bounded: bool  # growth_ratio <= 1 + max_growth


def judge_memory(rss_mb: Sequence[float], max_growth: float = MAX_GROWTH) -> MemoryVerdict:
    """Whether the resident memory after each episode, in order, stays bounded."""
    if len(rss_mb) == 0:
        raise ValueError("no episodes to judge")
    ref = reference_episode(len(rss_mb))
    at_ref, at_end = float(rss_mb[ref - 1]), float(rss_mb[-1])
    ratio = at_end / at_ref
    half = np.asarray(rss_mb[len(rss_mb) // 2 :], float)
    slope = float(np.polyfit(np.arange(len(half)), half, 1)[0]) if len(half) >= 2 else None
    return MemoryVerdict(ref, at_ref, at_end, round(ratio, 4),
                         None if slope is None else round(slope, 3),
                         ratio <= 1 + max_growth)  # fmt: skip


def failures(summary: dict) -> list[str]:
    """Why a soak failed, one phrase a reason; none if it passed."""
    why = []
    if not summary["memory_bounded"]:
        why.append(f"resident memory grew {summary['rss_growth_ratio']:.3f}× from episode "
                   f"{summary['reference_episode']} to the last (bound "
                   f"{1 + summary['max_growth']:.2f}×)")  # fmt: skip
    if summary["crashes"]:
        why.append(f"{summary['crashes']} of {summary['episodes']} episodes crashed")
    if summary["invariant_violations"]:
        broken = ", ".join(k for k, v in summary["invariants"].items() if v)
        why.append(f"{summary['invariant_violations']} invariant violations ({broken})")
    return why


def summarize(rows: list[dict], bench: SoakBench) -> dict:
    verdict = judge_memory([r["rss_mb"] for r in rows], bench.max_growth)
    ran = [r for r in rows if not r["crashed"]]
    invariants: dict[str, int] = {}
    for r in ran:
        for name, n in r["invariants"].items():
            invariants[name] = invariants.get(name, 0) + n
    walls = [r["task_seconds"] for r in rows]
    summary = {
        "station": next(s for s, c in RUN_CONFIGS.items() if isinstance(bench.run, c)),
        "placement": bench.run.placement, "episodes": len(rows), "seed": bench.seed,
        "minutes": bench.run.minutes, "masks": bench.run.masks,
        "crashes": len(rows) - len(ran),
        "crashed": [{k: r[k] for k in ("episode", "seed", "error")}
                    for r in rows if r["crashed"]],
        "invariant_violations": sum(invariants.values()), "invariants": invariants,
        "grasps_attempted": sum(r["grasps_attempted"] for r in ran),
        "episode_seconds_median": round(float(np.median(walls)), 2),
        "soak_seconds": round(float(np.sum(walls)), 1),
        "reference_episode": verdict.reference_episode,
        "rss_mb_first": rows[0]["rss_mb"],
        "rss_mb_reference": verdict.rss_mb_reference, "rss_mb_end": verdict.rss_mb_end,
        "rss_growth_ratio": verdict.growth_ratio,
        "rss_slope_mb_per_episode_second_half": verdict.slope_mb_per_episode,
        "max_growth": bench.max_growth, "memory_bounded": verdict.bounded,
        "versions": stack_versions(),
    }  # fmt: skip
    return summary | {"passed": not failures(summary)}


def plot_memory(rows: list[dict], summary: dict, path: Path) -> Path:
    """Resident memory after each episode, the bound it is held to, and the crashes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    episode = np.array([r["episode"] + 1 for r in rows])
    rss = np.array([r["rss_mb"] for r in rows])
    crashed = np.array([r["crashed"] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(episode, rss, ".-", lw=1, ms=3, label="after each episode")
    if crashed.any():
        ax.plot(episode[crashed], rss[crashed], "rx", label="crashed")
    ax.axhline((1 + summary["max_growth"]) * summary["rss_mb_reference"], color="C3", ls="--",
               lw=1, label=f"bound: {1 + summary['max_growth']:.2f}× episode "
               f"{summary['reference_episode']}'s")  # fmt: skip
    ax.axvline(summary["reference_episode"], color="0.6", lw=0.8)
    ax.set_xlabel("episode")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("resident memory (MB)")
    ax.set_title(f"soak, {summary['station']}: {summary['episodes']} episodes, growth "
                 f"{summary['rss_growth_ratio']:.3f}×")  # fmt: skip
    ax.legend(loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.replacing(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path


def memory_plot_path(out: Path) -> Path:
    """The memory plot beside the rows: soak.jsonl → soak_memory.png."""
    return out.with_name(f"{out.stem}_memory.png")


def run_soak(bench: SoakBench, out: Path | None, model: Path | None, progress=None) -> dict:
    """The soak's summary; with `out`, its rows there and its memory plot beside them."""
    bench.validate()
    tasks = [Task({"episode": i}, bench.seed + i, soaked_episode,
                  (replace(bench.run, seed=bench.seed + i), i, model))
             for i in range(bench.episodes)]  # fmt: skip
    rows = run_tasks(tasks, Where(), out, bench.settings(), progress, resume=False)
    summary = summarize(rows, bench)
    if out is not None:
        summary |= {"out": str(out), "plot": str(plot_memory(rows, summary,
                                                             memory_plot_path(out)))}
    return summary
