"""The ``gait`` figure of a walking run: when each foot stands, and what the trunk does.

Rows, one column per controller: the stance timeline of every foot (a bar where the foot
touches the ground, as the contact plant reports it); the trunk height error against its
start height [mm]; the trunk roll and pitch errors against the start pose [deg]. Drawn only
for runs of a walking gait (``gait.kind`` other than ``"stand"``).
"""

from __future__ import annotations

import numpy as np

from scenarios.log import RunLog
from scenarios.plots import (
    LEGEND,
    figure_title,
    finish_axes,
    foot_names,
    logs_with,
    panel_grid,
    runs,
)


def gait_figure(logs: list[RunLog], labels: list[str], title: str):
    """Stance timeline per foot, trunk height error [mm], roll/pitch errors [deg]."""
    pairs = [(log, label) for log, label in logs_with(logs, labels, "in_contact")
             if (log.scenario.get("gait") or {}).get("kind", "stand") != "stand"]
    if not pairs:
        return None
    fig, axes = panel_grid(3, len(pairs), 1.0 + 3.8 * len(pairs), 6.6, sharey="row")
    for col, (log, label) in enumerate(pairs):
        feet = foot_names(log, log.in_contact.shape[1])
        dt = float(log.t[1] - log.t[0]) if len(log.t) > 1 else 1e-3
        for i, foot in enumerate(feet):
            spans = [(float(log.t[a]), float(log.t[b] - log.t[a]) + dt)
                     for a, b in runs(log.in_contact[:, i])]
            axes[0, col].broken_barh(spans, (i - 0.35, 0.7), color=f"C{i}", label=foot)
        axes[0, col].set_yticks(range(len(feet)), feet, fontsize=7)
        axes[0, col].set_title(f"stance (foot on the ground): {label}", fontsize=8.5)
        trunk = log.trunk
        axes[1, col].plot(log.t, 1e3 * (trunk[:, 2] - trunk[0, 2]), color="C0", lw=0.9,
                          label="height")
        axes[1, col].set_title(f"trunk height - start height: {label}", fontsize=8.5)
        for j, (name, color) in enumerate((("roll", "C1"), ("pitch", "C2"))):
            axes[2, col].plot(log.t, np.degrees(trunk[:, 3 + j] - trunk[0, 3 + j]),
                              color=color, lw=0.9, label=name)
        axes[2, col].set_title(f"trunk roll / pitch - start: {label}", fontsize=8.5)
    axes[1, 0].set_ylabel("height error [mm]")
    axes[2, 0].set_ylabel("angle error [deg]")
    for ax in axes[1:, -1]:
        ax.legend(**LEGEND)
    finish_axes(axes)
    figure_title(fig, "gait", title, [p[0] for p in pairs], [p[1] for p in pairs])
    return fig
