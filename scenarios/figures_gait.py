"""The figures of a walking run: when each foot stands, what the trunk does, where it went.

``gait``, rows, one column per controller: the stance timeline of every foot (a bar where
the foot touches the ground, as the contact plant reports it); the trunk height error
[mm] and the trunk roll and pitch errors [deg], against the start pose on flat ground and
against the ground-following reference the run logged on shaped ground
(``trunk_reference``, what the metrics measure). Drawn only for runs of a walking gait
(``gait.kind`` other than ``"stand"``).

``path``, for walking runs whose trunk path moves (``gait.speed`` or ``gait.velocity``):
the trunk's track seen from above against its commanded path, with the shove
(``disturbance.pulse_*``) drawn as an arrow where it struck; the heading against the
command [deg]; the horizontal distance to the path's point of the same instant [mm], the
shove's window shaded; and the trunk's mean speed over the last gait cycle against the
command's [m/s].
"""

from __future__ import annotations

import numpy as np

from scenarios.log import RunLog
from scenarios.metrics import commanded_path
from scenarios.plots import (
    LEGEND,
    figure_title,
    finish_axes,
    foot_names,
    logs_with,
    new_figure,
    panel_grid,
    runs,
)
from scenarios.schema import from_dict
from wbc.legged.gait_plan import GaitPlan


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
        if "trunk_reference" in log.arrays:  # shaped ground: its ground-following reference
            reference = np.asarray(log.arrays["trunk_reference"], float)[:len(log.t)]
            against = "reference"
        else:
            reference = np.broadcast_to(trunk[0], trunk.shape)
            against = "start"
        axes[1, col].plot(log.t, 1e3 * (trunk[:, 2] - reference[:, 2]), color="C0", lw=0.9,
                          label="height")
        axes[1, col].set_title(f"trunk height - {against} height: {label}", fontsize=8.5)
        for j, (name, color) in enumerate((("roll", "C1"), ("pitch", "C2"))):
            axes[2, col].plot(log.t, np.degrees(trunk[:, 3 + j] - reference[:, 3 + j]),
                              color=color, lw=0.9, label=name)
        axes[2, col].set_title(f"trunk roll / pitch - {against}: {label}", fontsize=8.5)
    axes[1, 0].set_ylabel("height error [mm]")
    axes[2, 0].set_ylabel("angle error [deg]")
    for ax in axes[1:, -1]:
        ax.legend(**LEGEND)
    finish_axes(axes)
    figure_title(fig, "gait", title, [p[0] for p in pairs], [p[1] for p in pairs])
    return fig


def path_figure(logs: list[RunLog], labels: list[str], title: str):
    """Track against the commanded path, heading, path error, speed (module docstring)."""
    pairs = [(log, label) for log, label in logs_with(logs, labels, "trunk")
             if (log.scenario.get("gait") or {}).get("kind", "stand") != "stand"
             and from_dict(GaitPlan, log.scenario["gait"], "gait").path.moves]
    if not pairs:
        return None
    fig = new_figure(figsize=(11.0, 7.0), layout="constrained")
    top, heading, error, speed = fig.subplots(2, 2).flat
    for k, (log, label) in enumerate(pairs):
        trunk, t = log.trunk, log.t
        plan, reference, cycle = commanded_path(log)
        color = f"C{k}"
        if k == 0:
            top.plot(reference[:, 0], reference[:, 1], "k--", lw=1.0, label="commanded")
            heading.plot(t, np.degrees(reference[:, 2]), "k--", lw=1.0, label="commanded")
            speed.plot(t, np.hypot(reference[:, 3], reference[:, 4]), "k--", lw=1.0,
                       label="commanded")
        top.plot(trunk[:, 0], trunk[:, 1], color=color, lw=0.9, label=label)
        heading.plot(t, np.degrees(np.unwrap(trunk[:, 5])), color=color, lw=0.9, label=label)
        error.plot(t, 1e3 * np.hypot(*(trunk[:, :2] - reference[:, :2]).T), color=color,
                   lw=0.9, label=label)
        if 0 < cycle < len(t):
            mean = np.hypot(*(trunk[cycle:, :2] - trunk[:-cycle, :2]).T) / plan.period
            speed.plot(t[cycle:], mean, color=color, lw=0.9, label=label)
        _shove(log, top, error, trunk, k)
    top.set_aspect("equal", adjustable="datalim")
    top.set(xlabel="x [m]", ylabel="y [m]", title="trunk track, seen from above")
    heading.set(xlabel="time [s]", ylabel="heading [deg]", title="trunk heading")
    error.set(xlabel="time [s]", ylabel="distance [mm]",
              title="distance to the commanded path")
    speed.set(xlabel="time [s]", ylabel="speed [m/s]",
              title="mean speed over the last gait cycle")
    for ax in (top, heading, error, speed):
        ax.grid(alpha=0.3)
    for ax in (top, speed):
        ax.legend(**LEGEND)
    figure_title(fig, "path", title, [p[0] for p in pairs], [p[1] for p in pairs])
    return fig


def _shove(log: RunLog, top, error, trunk: np.ndarray, k: int) -> None:
    """The shove of ``disturbance.pulse_*``: an arrow on the track, its window shaded."""
    d = log.scenario.get("disturbance") or {}
    amplitude, start = d.get("pulse_amplitude", 0.0), d.get("pulse_time", 0.0)
    duration = d.get("pulse_duration", 0.0)
    if not amplitude or not duration or start > log.t[-1]:
        return
    i = min(int(np.searchsorted(log.t, start)), len(log.t) - 1)
    direction = np.asarray(d.get("direction", [1.0, 0.0, 0.0]), float)[:2]
    if np.linalg.norm(direction) > 0.0:
        arrow = 0.25 * np.sign(amplitude) * direction / np.linalg.norm(direction)
        top.annotate("", xy=trunk[i, :2], xytext=trunk[i, :2] - arrow,
                     arrowprops=dict(arrowstyle="->", color="C3", lw=1.5))
    if k == 0:
        top.plot([], [], color="C3", label=f"shove {abs(amplitude):g} N x {duration:g} s")
        error.axvspan(start, start + duration, color="C3", alpha=0.15, lw=0)
