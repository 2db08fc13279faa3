"""The learned residual of a toss (TossingBot's idea, in its simplest form): per item kind, how
much of the commanded speed the item really flies with.

A throw released at p_R along elevation θ comes down at p_land. The drag-free speed that would
have landed there from p_R at θ is v_eff = release_speed(p_R, p_land, θ); the kind's ratio is
ρ = v_eff / v_commanded (below 1 where air drag or slip at release robs the flight). To land
on a target the arm then commands v / ρ (`release.plan_release(..., flight_ratio=ρ)`). The
ratios are fitted from simulated throws (`wastesort bench toss --out`, then `wastesort
fit-toss-residual`) and ship as a small JSON table.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wastesort.errors import WastesortError

from .ballistics import release_speed

MODELS = Path(__file__).resolve().parents[3] / "models"
DEFAULT_RESIDUAL = MODELS / "toss_residual.json"  # the UR5e's, on the conveyor


def residual_path(robot: str) -> Path:
    """The shipped table of an arm: items leave each arm's pads a little differently (the UR5e
    throws with the tool level, the iiwa with it pitching), so each has its own."""
    return DEFAULT_RESIDUAL if robot == "ur5e" else MODELS / f"toss_residual_{robot}.json"


@dataclass(frozen=True)
class TossResidual:
    ratios: dict[str, float] = field(default_factory=dict)  # kind → ρ; 1 for a kind not seen

    def ratio(self, kind: str | None) -> float:
        return self.ratios.get(kind or "", 1.0)


def flight_ratio(
    p_R: np.ndarray, theta: float, v_commanded: float, p_land: np.ndarray
) -> float | None:
    """ρ of one throw, None where no drag-free throw at θ reaches the landing point."""
    v_eff = release_speed(np.asarray(p_R, float), np.asarray(p_land, float), theta)
    return None if v_eff is None or v_commanded <= 0 else v_eff / v_commanded


def fit_residual(rows: list[dict], min_throws: int = 3) -> tuple[TossResidual, dict]:
    """Median ρ per kind over the rows that carry one (the median, so that a throw that hit a
    rim and bounced does not drag a kind's ratio); kinds with fewer than `min_throws` are left
    at 1. Returns the table and a report of throws and spread per kind."""
    by_kind: dict[str, list[float]] = {}
    for r in rows:
        if r.get("ratio") is not None and r.get("kind"):
            by_kind.setdefault(r["kind"], []).append(float(r["ratio"]))
    ratios, report = {}, {}
    for kind, values in sorted(by_kind.items()):
        v = np.array(values)
        report[kind] = {"throws": len(v), "median": round(float(np.median(v)), 4),
                        "std": round(float(v.std()), 4)}  # fmt: skip
        if len(v) >= min_throws:
            ratios[kind] = round(float(np.median(v)), 4)
    return TossResidual(ratios), report


def save_residual(path: Path, residual: TossResidual, report: dict, made_with: str) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    body = {"ratios": residual.ratios, "report": report, "made_with": made_with}
    Path(path).write_text(json.dumps(body, indent=1) + "\n")


@functools.lru_cache
def load_residual(path: Path = DEFAULT_RESIDUAL) -> TossResidual:
    """The shipped table, or no correction when none ships."""
    if not Path(path).is_file():
        return TossResidual()
    try:
        ratios = json.loads(Path(path).read_bytes())["ratios"]
        if not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < float("inf")
            for v in ratios.values()
        ):
            raise ValueError("ratios must be finite numbers > 0")
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise WastesortError(f"{path}: not a toss residual table ({e})") from None
    return TossResidual({str(k): float(v) for k, v in ratios.items()})
