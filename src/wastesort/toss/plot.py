"""The θ sweep as a figure: chance of landing in the bin against the release elevation."""

from __future__ import annotations

from pathlib import Path


def plot_theta_sweep(sweep: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    theta = sweep["theta_deg"]
    for k, (name, c) in enumerate(sweep["curves"].items()):
        colour = f"C{k}"
        ax.plot(theta, c["any_line"], "--", color=colour, label=f"{name}: any line (ballistics)")
        ax.plot(theta, c["ur5e"], "-", color=colour, label=f"{name}: lines the UR5e can follow")
        best = sweep["best_theta_deg"][name]["ur5e"]
        ax.plot([best], [c["ur5e"][theta.index(best)]], "o", color=colour)
    ax.set_xlabel("release elevation θ (deg)")
    ax.set_ylabel("P(land in bin)")
    ax.set_ylim(-0.02, 1.05)
    ax.set_title(f"toss into {sweep['bin']}: best start per θ, dots mark θ*")
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
