"""A run's figures: items sorted and released over simulated time, where released items came
to rest around the bins, coloured by the bin each was aimed at, and a mobile robot's map."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wastesort.atomic import replacing


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_throughput(events: list[dict], sim_seconds: float, out: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, label in (("released", "released"), ("sorted", "in the right bin")):
        t = sorted(e["t"] for e in events if e["event"] == name)
        ax.step([0.0, *t, sim_seconds], [0, *range(1, len(t) + 1), len(t)], where="post",
                label=f"{label}: {3600 * len(t) / max(sim_seconds, 1e-9):.0f}/h")  # fmt: skip
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("items")
    ax.legend(loc="upper left")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    with replacing(out) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return out


def plot_landings(lots: list[dict], bins: list[dict], out: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    colour = {b["name"]: f"C{k}" for k, b in enumerate(bins)}
    for b in bins:
        c, s, yaw = np.asarray(b["p_W"]), np.asarray(b["size"][:2]) / 2, b["yaw"]
        R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * s
        xy = corners @ R.T + c[:2]
        ax.plot(xy[:, 0], xy[:, 1], "-", color=colour[b["name"]], lw=1.5)
        ax.text(c[0], c[1] - s.max() - 0.05, b["name"], ha="center", fontsize=8)
    for lot in lots:
        if lot.get("p_rest_W") and lot.get("target") in colour:
            p = lot["p_rest_W"]
            ok = lot["landed_in"] == lot["target"]
            ax.plot(p[0], p[1], "o" if ok else "x", color=colour[lot["target"]], ms=4)
    ax.plot([0], [0], "k+", ms=10)
    return _save_plan_view(plt, fig, ax, "where released items came to rest (x: outside the bin "
                           "aimed at)", out)  # fmt: skip


def _save_plan_view(plt, fig, ax, title: str, out: Path) -> Path:
    """A top-down figure's axes in metres, equal, titled; written to `out`."""
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    with replacing(out) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return out


FATE_MARK = {"sorted": ("o", "C2"), "wrong_bin": ("s", "C1"), None: ("x", "C3")}


def plot_floor_map(room: dict, lots: list[dict], out: Path) -> Path:
    """Top-down: the walls, the obstacles, the path the base drove, and each item where it lay
    at the start, marked by its fate (o right bin, s wrong bin, x left or lost)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    h = room["room"] / 2
    ax.plot([-h, h, h, -h, -h], [-h, -h, h, h, -h], "k-", lw=2)
    for x, y, sx, sy, _ in room["obstacles"]:
        ax.add_patch(plt.Rectangle((x - sx / 2, y - sy / 2), sx, sy, color="0.55"))
    path = np.asarray(room["path"])
    if len(path):
        ax.plot(path[:, 0], path[:, 1], "-", color="C0", lw=1, label="base path")
        ax.plot(*path[0], "k^", ms=8)
    for lot in lots:
        p = room["starts"][lot["item"]]
        mark, colour = FATE_MARK.get(lot.get("fate"), FATE_MARK[None])
        ax.plot(p[0], p[1], mark, color=colour, ms=6)
        ax.text(p[0] + 0.08, p[1] + 0.08, lot["kind"], fontsize=6)
    title = "room, base path, items by fate (o right bin, s wrong bin, x not)"
    return _save_plan_view(plt, fig, ax, title, out)
