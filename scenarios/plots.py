"""Figures in the paper's style: the tool position per task axis against the command, one
panel per controller."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from scenarios.log import RunLog  # noqa: E402

AXIS_COLORS = {"x": "C0", "y": "C2", "z": "C3"}
TITLES = {"pd": "Cartesian PD", "l1": "L1 adaptive", "l1pd": "L1 + Cartesian PD",
          "l1pd_ff": "L1 + PD + K_g r"}


def tracking_figure(logs: list[RunLog], title: str, path: str | Path) -> Path:
    """Write a PNG with x_e(t), z_e(t) and their commands for each controller."""
    fig, axes = plt.subplots(1, len(logs), figsize=(4.6 * len(logs), 3.6), sharey=True,
                             squeeze=False)
    for ax, log in zip(axes[0], logs, strict=True):
        t, ee, r = log.t, log.ee, log.r
        for i, (axis, world) in enumerate(zip(log.axes, log.axes_index, strict=True)):
            color = AXIS_COLORS[axis]
            ax.plot(t, ee[:, world], color=color, label=f"${axis}_e$")
            ax.plot(t, r[:, i], color=color, ls="--", lw=1.0, label=f"$r_{axis}$")
        base, _, allocator = log.controller.partition("@")
        name = TITLES.get(base, base) + (f" ({allocator})" if allocator else "")
        if log.status != "ok":
            name += f" ({log.status})"
        ax.set_title(name)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("end-effector position [m]")
    axes[0][-1].legend(loc="center right", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
