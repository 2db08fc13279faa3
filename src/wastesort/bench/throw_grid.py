"""DrakeSort's Table I, reproduced on the pedestals station's iiwa 14: throws at the paper's 20
targets (left, right, forward, left-forward, right-forward × 0.5–2.0 m from the base, z = 0.2),
one bin at a time, with items of three kinds standing in for its YCB objects.

Each trial: a station whose one throw bin stands with its opening's centre at the target (its
rim at the paper's z = 0.2), an item of the trial's kind handed into the closed gripper at the
ready pose (the throw, not the pick, is measured here; `bench grasp` measures the picks), then
the throw. S1: the pads still hold the item when the open command goes out (retained from
throw start to release); S2: the item comes to rest in the target bin. A throw the planner
cannot give within the arm's joint limits counts as thrown by neither, with its reason. The
landing error is the plan-view distance from the opening's centre to where the item came down
through the rim's height.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from wastesort import stations
from wastesort.errors import ConfigError
from wastesort.runs.ledger import fraction, median
from wastesort.runs.pedestals import ARC_GRID, THROW_LIMITS, THROWS
from wastesort.skills.arc_throw import arc_toss, arcs_for, why_no_arcs
from wastesort.skills.keyframe_throw import keyframe_toss, keyframes_for
from wastesort.skills.throw import bin_target
from wastesort.tasks import Task, Where, run_tasks, settings_of, succeeded
from wastesort.toss.keyframes import TABLE_I, TARGET_Z_M
from wastesort.toss.residual import TossResidual, flight_ratio, load_residual, residual_path
from wastesort.world.config_file import station_layout
from wastesort.world.layouts import BinPlacement
from wastesort.world.taxonomy import KINDS, MATERIAL_BIN, material_of

from .grasp import wilson95

# The YCB cracker box, sugar box and tomato soup can of the paper, by our nearest kinds.
STAND_INS = ("cardboard_box", "drink_carton", "food_can")
BIN_SIZE_M = (0.5, 0.5, TARGET_Z_M)  # the throw bins' opening, rim at the paper's target height
HAND_OVER_FAILED = "hand-over failed"
PAD_DEPTH_M = 0.03  # the held item's back face this far behind the TCP, along the approach


@dataclass(frozen=True)
class ThrowGridBench:
    throw: str = "arc"
    trials: int = 3  # per target
    kinds: tuple[str, ...] = STAND_INS  # taken in turn over a target's trials
    seed: int = 9500
    residual: bool = True  # arc only: the keyframes take no correction, as in the paper
    grip_n: float = 20.0
    speed_fraction: float = 1.0  # of the iiwa 14's datasheet joint limits
    targets: tuple[int, ...] | None = None  # rows of Table I to throw at (0–19); None: all

    def validate(self) -> None:
        if self.throw not in THROWS:
            raise ConfigError("throw", f"unknown {self.throw!r}; known: {', '.join(THROWS)}")
        if self.trials < 1:
            raise ConfigError("trials", f"must be >= 1, got {self.trials}")
        for k in self.kinds:
            if k not in KINDS:
                raise ConfigError("kind", f"unknown item kind {k!r}; known: {', '.join(KINDS)}")
        if not self.kinds:
            raise ConfigError("kind", "name at least one kind")
        for t in self.targets or ():
            if not 0 <= t < len(TABLE_I):
                raise ConfigError("target", f"must be a row of Table I, 0–19, got {t}")

    def cells(self) -> list[int]:
        return list(range(len(TABLE_I))) if self.targets is None else sorted(set(self.targets))


def grid_layout(kind: str, x: float, y: float):
    """The pedestals station with one bin whose centre is (x, y) from the arm's base, and the
    collection bin out of the way of every target."""
    base = station_layout("pedestals")
    p_bin = (base.robot_x + x, y)
    bin_ = BinPlacement(MATERIAL_BIN[material_of(kind)].value, *p_bin, size=BIN_SIZE_M)
    collect = replace(base.collection_bin, x=base.robot_x - 1.5, y=-2.4)
    # The pedestals stand clear of the targets: one, behind the base.
    return replace(base, kinds=(kind,), throw_bins=[bin_], collection_bin=collect,
                   pedestal_x=base.robot_x - 1.0, pedestal_y=(1.5,), max_throw_m=3.0,
                   randomize=False)  # fmt: skip


def hand_over(station, item: int, grip_n: float) -> bool:
    """Set `item` between the open pads, its shortest side across them, its longest across the
    approach and its back face just inside the pads' inner end (the 2F-85's pads span 3.3 cm
    back from the TCP), close at `grip_n`, and let it settle: True if the pads hold it (by the
    gripper's reading)."""
    sc, drive, d = station.scene, station.drive, station.scene.data
    X = drive.state.X_WG(d)
    ext = np.asarray(sc.items[item].extents)
    order = np.argsort(ext)  # item axes: shortest, middle, longest
    R_TI = np.zeros((3, 3))
    R_TI[1, order[0]] = 1.0  # shortest along the closing axis (TCP y)
    R_TI[2, order[1]] = 1.0  # middle along the approach (TCP z)
    R_TI[0, order[2]] = 1.0
    if np.linalg.det(R_TI) < 0:
        R_TI[0] *= -1
    q = Rotation.from_matrix(X[:3, :3] @ R_TI).as_quat()  # x, y, z, w
    p_W = X[:3, 3] + X[:3, 2] * (ext[order[1]] / 2 - PAD_DEPTH_M)
    quat = (q[3], q[0], q[1], q[2])
    drive.gripper.close(grip_n)
    # Held where it is, as a hand holds it out, until the pads grip it; then let go of it.
    for _ in range(round(1.0 / sc.model.opt.timestep)):
        sc.set_item_pose(item, p_W, quat)
        station.step()
        if drive.gripper.holds(d, 0.5 * grip_n):
            break
    station.run(0.3)
    return drive.gripper.holds(d)


def trial(cfg: ThrowGridBench, cell: int, k: int, residual: TossResidual) -> dict:
    row_i = TABLE_I[cell]
    kind = cfg.kinds[k % len(cfg.kinds)]
    st = stations.build("pedestals", grid_layout(kind, row_i.x, row_i.y), cfg.seed + 100 * cell + k)
    row: dict = {"cell": cell, "trial": k, "kind": kind, "direction": row_i.direction,
                 "x": row_i.x, "y": row_i.y, "thrown": False}  # fmt: skip
    item, site = 0, st.scene.bins[1]
    target = bin_target(st, site)
    if cfg.throw == "keyframes":  # the planner's values for the target, thrown or not
        row["keyframes"] = _keyframe_columns(st, target)
    if not hand_over(st, item, cfg.grip_n):
        return row | {"reason": HAND_OVER_FAILED}
    rim_z = float(target.p_W[2])
    if cfg.throw == "arc":
        plans = arcs_for(st, target, residual.ratio(kind), cfg.speed_fraction, ARC_GRID,
                         THROW_LIMITS)  # fmt: skip
        out, used = arc_toss(st, item, plans, rim_z, THROW_LIMITS, watch_s=2.0,
                             speed_fraction=cfg.speed_fraction)  # fmt: skip
    else:
        out, used = keyframe_toss(st, item, target, cfg.speed_fraction, THROW_LIMITS, watch_s=2.0)
    if used is None:
        reason = out.reason
        if cfg.throw == "arc" and not plans:
            reason = why_no_arcs(st, target, cfg.speed_fraction, ARC_GRID)
        return row | {"reason": reason}
    speed = used.speed if cfg.throw == "arc" else used.v_throw
    # S2 as the paper counts it: given S1, the item comes to rest in the target bin.
    s1 = bool(out.held_at_open)
    row |= {"thrown": True, "s1": s1, "s2": s1 and out.bin == site.name,
            "landed_in": out.bin, "speed": round(float(speed), 3)}  # fmt: skip
    if out.p_land_W is not None:
        row["landing_error_m"] = round(float(np.hypot(*(out.p_land_W - target.p_W)[:2])), 4)
        p_base = st.drive.p_W_base
        row["p_land_from_base"] = [round(float(out.p_land_W[i] - p_base[i]), 4) for i in (0, 1)]
        if cfg.throw == "arc":  # what `fit-toss-residual` fits: flown over commanded speed
            ratio = flight_ratio(used.p_release_W, used.theta, used.speed, out.p_land_W)
            row["ratio"] = None if ratio is None else round(ratio, 4)
    return row


def _cell(cfg: ThrowGridBench, c: int, rows: list[dict]) -> dict:
    """One target's figures over the trials whose item was handed over (S1 and S2 are the
    throw's; a failed hand-over is the bench's, counted apart)."""
    paper = TABLE_I[c]
    held = [r for r in rows if r.get("reason") != HAND_OVER_FAILED]
    errors = [r["landing_error_m"] for r in held if "landing_error_m" in r]
    cell = {"direction": paper.direction, "x": paper.x, "y": paper.y, "trials": len(held),
            "hand_over_failed": len(rows) - len(held),
            "thrown": sum(r["thrown"] for r in held),
            "s1": fraction(sum(r.get("s1", False) for r in held), len(held)),
            "s2": fraction(sum(r.get("s2", False) for r in held), len(held)),
            "landing_error_m_median": median(errors),
            "not_thrown": sorted({r["reason"] for r in held if not r["thrown"]})}  # fmt: skip
    if cfg.throw == "keyframes":
        cell |= rows[0].get("keyframes", {}) | {"paper": {"opt_dist": paper.opt_dist,
                "opt_lift": paper.opt_lift, "v_throw": paper.v_throw,
                "t_swing": paper.t_swing}}  # fmt: skip
    return cell


def _keyframe_columns(st, target) -> dict:
    """Our eq. 2–4 values for the target from the station's throw_start."""
    k = keyframes_for(st, target)
    if k is None:
        return {}
    return {"opt_dist": round(k.d_throw_m, 3), "opt_lift": round(k.h_lift_m, 3),
            "v_throw": round(k.v_throw, 3), "t_swing": round(k.t_swing_s, 4)}  # fmt: skip


def run(
    cfg: ThrowGridBench, progress=None, where: Where = Where(), out: Path | None = None
) -> dict:
    cfg.validate()
    use = cfg.residual and cfg.throw == "arc"
    residual = load_residual(residual_path("iiwa14")) if use else TossResidual()
    tasks = [Task({"cell": c, "trial": k}, cfg.seed, trial, (cfg, c, k, residual))
             for c in cfg.cells() for k in range(cfg.trials)]  # fmt: skip
    rows_file = None if out is None else out / "throw_grid.jsonl"
    every = run_tasks(tasks, where, rows_file, settings_of(cfg, "trials", "targets"), progress)
    failed = len(every) - len(rows := succeeded(every))
    cells = [_cell(cfg, c, [r for r in rows if r["cell"] == c]) for c in cfg.cells()]
    held = [r for r in rows if r.get("reason") != HAND_OVER_FAILED]
    n = len(held)
    errors = [r["landing_error_m"] for r in held if "landing_error_m" in r]
    s2_all = sum(r.get("s2", False) for r in held)
    result = {
        "throw": cfg.throw,
        "trials_per_target": cfg.trials,
        "kinds": list(cfg.kinds),
        "seed": cfg.seed,
        "residual": bool(cfg.residual and cfg.throw == "arc"),
        "trials": len(rows),
        "failed_trials": failed,
        "hand_over_failed": len(rows) - n,
        "thrown": sum(r["thrown"] for r in held),
        "s1": fraction(sum(r.get("s1", False) for r in held), n),
        "s2": fraction(s2_all, n),
        "s2_ci95": list(wilson95(s2_all, n)),
        "landing_error_m_median": median(errors),
        "targets": len(cells),
        "targets_meeting_s1_0.98_s2_0.95": sum(
            c["s1"] is not None and c["s1"] >= 0.98 and c["s2"] >= 0.95 for c in cells
        ),
        "cells": cells,
    }
    if out is not None:
        plot_grid(result, rows, out / "throw_grid.png")
    return result


def plot_grid(result: dict, rows: list[dict], path: Path) -> None:
    """The 20 targets in plan view from the base, each coloured by its S2, with where the items
    came down."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 6))
    half = BIN_SIZE_M[0] / 2
    for c in result["cells"]:
        colour = "0.6" if c["s2"] is None else plt.cm.RdYlGn(c["s2"])
        ax.add_patch(plt.Rectangle((c["x"] - half, c["y"] - half), 2 * half, 2 * half,
                                   fill=False, edgecolor=colour, lw=2))  # fmt: skip
        label = "–" if c["s2"] is None else f"{c['s2']:.2f}"
        ax.annotate(label, (c["x"], c["y"] + half + 0.03), ha="center", fontsize=7)
    hits = [r["p_land_from_base"] for r in rows if "p_land_from_base" in r]
    if hits:
        x, y = np.array(hits).T
        ax.scatter(x, y, s=6, c="k", label="came down through the rim height")
        ax.legend(loc="lower left", fontsize=7)
    ax.plot(0, 0, "b^", ms=9)
    ax.set_aspect("equal")
    ax.set_xlim(-0.6, 2.5)
    ax.set_ylim(-2.5, 2.5)
    ax.set_xlabel("x from the base (m)")
    ax.set_ylabel("y from the base (m)")
    ax.set_title(f"throw-grid, {result['throw']}: S2 per target (colour), landings (dots)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
