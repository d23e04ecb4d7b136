"""Per-run figures of one scenario (one or more controllers), and ``l1wbc plot RUN_DIR``.

:func:`build_figures` draws, from the logs alone (names and limits from ``log.meta`` and
the resolved scenario, never guessed from array shapes):

* ``error``: tool error p - r per task axis [mm], one panel per axis, one line per
  controller (the command's ramp shaded);
* ``efforts``: one panel per actuator group and controller; the paper's 2-actuator robot
  in its units (F_b [N], tau [N m]) with the limits dashed, robots with many actuators as
  |tau| / limit [%] per group (legs, arm, rail); ticks where some effort of the panel is
  at >= ``SATURATED`` of its limit are shaded;
* ``sigma``: the L1 estimates sigma1 (matched [N]) and sigma2 (unmatched [m/s]) per axis,
  L1 controllers only;
* ``push``: the external force on the base [N] and the tool error norm [mm], when a push
  is nonzero;
* ``qp``: allocator diagnostics per tick (solve time [us], iterations, fallbacks) when the
  runs have them: ``log.qp_info`` in memory, or the ``qp_solve_us``, ``qp_iterations``,
  ``qp_fallback`` arrays of a saved log (see :func:`qp_arrays`);
* ``contacts``: normal force per foot [N] with the QP's minimum, cumulative slip [mm];
* ``gait`` (walking runs, :mod:`scenarios.figures_gait`): the stance timeline per foot and
  the trunk's height and roll/pitch errors;
* ``path`` (walking runs on a moving path, :mod:`scenarios.figures_gait`): the trunk's
  track against the commanded path, heading, distance to the path, and speed.

Every title names the controllers with their allocator; legends sit outside the axes.
Importing this module does not import matplotlib (a run that writes no figure never does).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from scenarios.figures_gait import gait_figure, path_figure
from scenarios.log import RunLog
from scenarios.plots import (
    LEGEND,
    actuator_groups,
    actuator_names,
    allocator_of,
    controller_label,
    effort_limits,
    figure_title,
    finish_axes,
    foot_names,
    logs_with,
    panel_grid,
    qp_series,
    running_median,
    runs,
)
from scenarios.validation import check_name

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

SATURATED = 0.999
"""An effort at or above this fraction of its limit counts as saturated."""
PLANAR_EFFORTS = {"base_x": ("F_b", "N"), "arm": ("\\tau", "N m")}
"""The paper robot's actuators, plotted in their own units."""
DPI = 110
MEDIAN_TICKS = 51
"""Window of the running median drawn over the per-tick QP solve times [ticks]."""


# --- drawing helpers -------------------------------------------------------------------------

def _shade(ax: Axes, t: np.ndarray, mask: np.ndarray, label: str, gid: str = "saturation",
           **style: object) -> None:
    """Shade the ticks where ``mask`` holds (one artist, with ``gid``)."""
    if not mask.any():
        return
    dt = float(t[1] - t[0]) if len(t) > 1 else 1e-3
    spans = [(float(t[a]), float(t[b] - t[a]) + dt) for a, b in runs(mask)]
    bars = ax.broken_barh(spans, (0.0, 1.0), transform=ax.get_xaxis_transform(),
                          label=label, **({"color": "C3", "alpha": 0.18, "lw": 0} | style))
    bars.set_gid(gid)


def _ramp(ax: Axes, log: RunLog) -> None:
    """Shade the command's ramp [t_start, t_end] (clipped to the run) in grey."""
    command = log.scenario.get("command") or {}
    if "t_start" in command and "t_end" in command and len(log.t):
        start, end = command["t_start"], min(command["t_end"], float(log.t[-1]))
        if end > start:
            ax.axvspan(start, end, color="0.85", alpha=0.5, lw=0, label="command ramp",
                       zorder=0)


def _row_legend(row: np.ndarray) -> None:
    """One legend right of the row's last panel with every label of the row, once."""
    seen: dict[str, object] = {}
    for ax in row:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, handle)
    items = sorted(seen.items(), key=lambda p: p[1].get_gid() is not None)  # data first
    if items:
        row[-1].legend([h for _, h in items], [label for label, _ in items], **LEGEND,
                       ncols=1 + (len(seen) - 1) // 14)


# --- the figures ---------------------------------------------------------------------------

def error_figure(logs: list[RunLog], labels: list[str], title: str) -> Figure:
    """Tool error p - r per task axis [mm]: one panel per axis (titled by its name)."""
    names = logs[0].axes
    fig, axes = panel_grid(len(names), 1, 8.0, 1.0 + 1.9 * len(names))
    for row, axis in enumerate(names):
        ax = axes[row, 0]
        _ramp(ax, logs[0])
        for j, (log, label) in enumerate(zip(logs, labels, strict=True)):
            if axis in log.axes and len(log.t):
                i = log.axes.index(axis)
                error = 1e3 * (log.ee[:, log.axes_index[i]] - log.r[:, i])
                ax.plot(log.t, error, color=f"C{j}", lw=1.0, label=label)
        ax.set_title(f"{axis}: tool error $e_{axis} = p_{axis} - r_{axis}$", fontsize=9)
        ax.set_ylabel(f"$e_{axis}$ [mm]")
    axes[0, 0].legend(**LEGEND)
    finish_axes(axes)
    figure_title(fig, "tracking error", title, logs, labels)
    return fig


def efforts_figure(logs: list[RunLog], labels: list[str], title: str) -> Figure:
    """Efforts per actuator group (rows) and controller (columns), saturation shaded."""
    names = actuator_names(logs[0])
    planar = len(names) <= 2
    groups = ({n: [i] for i, n in enumerate(names)} if planar
              else actuator_groups(names))
    fig, axes = panel_grid(len(groups), len(logs), 1.0 + 3.6 * len(logs),
                        1.0 + (2.1 if planar else 2.6) * len(groups), sharey="row")
    for col, (log, label) in enumerate(zip(logs, labels, strict=True)):
        limit, tau = effort_limits(log), log.tau
        for row, (group, idx) in enumerate(groups.items()):
            ax = axes[row, col]
            sat = (np.abs(tau[:, idx]) >= SATURATED * limit[idx]).any(axis=1)
            share = f"\nsaturated {100 * sat.mean():.0f} % of ticks" if sat.any() else ""
            if planar:
                _planar_effort(ax, log, idx[0], names[idx[0]], limit[idx[0]], col, label)
            else:
                _group_effort(ax, log, idx, names, limit, group)
            _shade(ax, log.t, sat, f"|effort| >= {100 * SATURATED:.1f} % of limit")
            ax.set_title(f"{ax.get_title()}: {label}{share}", fontsize=8.5)
    for row in axes:
        _row_legend(row)
        for ax in row[1:]:
            ax.set_ylabel("")
    finish_axes(axes)
    figure_title(fig, "efforts", title, logs, labels)
    return fig


def _planar_effort(ax: Axes, log: RunLog, i: int, name: str, limit: float, col: int,
                   label: str) -> None:
    symbol, unit = PLANAR_EFFORTS.get(name, (name, "N or N m"))
    ax.plot(log.t, log.tau[:, i], color=f"C{col}", lw=1.0, label=label)
    if np.isfinite(limit):
        for sign in (1.0, -1.0):
            line = ax.axhline(sign * limit, color="k", ls="--", lw=0.9,
                              label=f"limit $\\pm${limit:g} {unit}" if sign > 0 else None)
            line.set_gid("limit")
    ax.set_title(f"${symbol}$ ({name})")
    ax.set_ylabel(f"${symbol}$ [{unit}]")


def _group_effort(ax: Axes, log: RunLog, idx: list[int], names: list[str],
                  limit: np.ndarray, group: str) -> None:
    styles = ("-", "--", ":")
    legs: dict[str, int] = {}
    finite = [i for i in idx if np.isfinite(limit[i])]
    for n, i in enumerate(finite):
        name = names[i]
        if group == "legs":
            name = name.removesuffix("_joint")
            leg = legs.setdefault(name[:2], len(legs))
            style = dict(color=f"C{leg}", ls=styles[sum(1 for j in finite[:n]
                                                         if names[j][:2] == name[:2]) % 3])
        else:
            style = dict(color=f"C{n % 10}", ls="-")
        ax.plot(log.t, 100 * np.abs(log.tau[:, i]) / limit[i], lw=0.9, label=name, **style)
    line = ax.axhline(100.0, color="k", ls="--", lw=0.9, label="limit (100 %)")
    line.set_gid("limit")
    unlimited = len(idx) - len(finite)
    ax.set_title(group + (f" ({unlimited} without a limit, not shown)" if unlimited else ""))
    ax.set_ylabel("|effort| / limit [%]")
    ax.set_ylim(bottom=0.0)


def sigma_figure(logs: list[RunLog], labels: list[str], title: str) -> Figure | None:
    """L1 estimates: sigma1 (matched, [N]) and sigma2 (unmatched, [m/s]) per task axis."""
    pairs = [(log, label) for log, label in zip(logs, labels, strict=True)
             if log.sigma.ndim == 2 and log.sigma.shape[1]]
    if not pairs:
        return None
    names = pairs[0][0].axes
    k = len(names)
    fig, axes = panel_grid(k, 2, 10.0, 1.0 + 1.9 * k, sharey=False)
    for j, (log, label) in enumerate(pairs):
        if log.sigma.shape[1] != 2 * k:
            continue
        for i in range(k):
            for col in range(2):
                axes[i, col].plot(log.t, log.sigma[:, col * k + i], color=f"C{j}", lw=1.0,
                                  label=label)
    for i, axis in enumerate(names):
        axes[i, 0].set_title(f"$\\sigma_{{1,{axis}}}$ (matched)", fontsize=9)
        axes[i, 0].set_ylabel(f"$\\sigma_{{1,{axis}}}$ [N]")
        axes[i, 1].set_title(f"$\\sigma_{{2,{axis}}}$ (unmatched)", fontsize=9)
        axes[i, 1].set_ylabel(f"$\\sigma_{{2,{axis}}}$ [m/s]")
    axes[0, 1].legend(**LEGEND)
    finish_axes(axes)
    figure_title(fig, "L1 adaptive estimates", title, [p[0] for p in pairs],
              [p[1] for p in pairs])
    return fig


def push_figure(logs: list[RunLog], labels: list[str], title: str) -> Figure | None:
    """The push on the base per world axis [N] and every controller's |p - r| [mm]."""
    longest = max(logs, key=lambda log: len(log.t))
    if not len(longest.t) or not np.any(longest.push):
        return None
    fig, axes = panel_grid(2, 1, 8.0, 4.8)
    for i, axis in enumerate("xyz"):
        if np.any(longest.push[:, i]):
            axes[0, 0].plot(longest.t, longest.push[:, i], color=f"C{i}", label=f"push {axis}")
    axes[0, 0].set_title("external force on the base", fontsize=9)
    axes[0, 0].set_ylabel("push [N]")
    for j, (log, label) in enumerate(zip(logs, labels, strict=True)):
        error = np.linalg.norm(log.ee[:, log.axes_index] - log.r, axis=1)
        axes[1, 0].plot(log.t, 1e3 * error, color=f"C{j}", lw=1.0, label=label)
    axes[1, 0].set_title("tool error norm |p - r|", fontsize=9)
    axes[1, 0].set_ylabel("|p - r| [mm]")
    for ax in axes[:, 0]:
        ax.legend(**LEGEND)
    finish_axes(axes)
    figure_title(fig, "push", title, logs, labels)
    return fig


def qp_figure(logs: list[RunLog], labels: list[str], title: str) -> Figure | None:
    """Per-tick QP solve time [us] (log scale) and iterations; fallback ticks shaded."""
    data = [(log, label, s) for log, label in zip(logs, labels, strict=True)
            if (s := qp_series(log)) is not None]
    if not data:
        return None
    fig, axes = panel_grid(2, 1, 8.0, 4.8)
    for j, (log, label, s) in enumerate(data):
        t = log.t[:len(s["qp_solve_us"])]
        us = s["qp_solve_us"]
        finite = us[np.isfinite(us)]
        stats = (f"median {np.median(finite):.0f} us, p99 {np.percentile(finite, 99):.0f} us"
                 if len(finite) else "no timing")
        fails = int(s["qp_fallback"].sum())
        axes[0, 0].plot(t, us, color=f"C{j}", lw=0.5, alpha=0.35)
        axes[0, 0].plot(t, running_median(us, MEDIAN_TICKS), color=f"C{j}", lw=1.2,
                        label=f"{label}:\n{stats}\n(line: {MEDIAN_TICKS}-tick median)")
        axes[1, 0].plot(t, s["qp_iterations"], color=f"C{j}", lw=0.8,
                        label=f"{label}:\n{fails} fallback ticks")
        for ax in axes[:, 0]:
            _shade(ax, t, s["qp_fallback"], f"{label}: QP failed (fallback)", "fallback",
                   color=f"C{j}", alpha=0.25)
    axes[0, 0].set_yscale("log")
    axes[0, 0].set_title("QP solve time per tick", fontsize=9)
    axes[0, 0].set_ylabel("solve time [us]")
    axes[1, 0].set_title("QP iterations per tick (shaded: fallback ticks)", fontsize=9)
    axes[1, 0].set_ylabel("iterations")
    for ax in axes[:, 0]:
        ax.legend(**LEGEND)
    finish_axes(axes)
    figure_title(fig, "allocator diagnostics", title, [d[0] for d in data], [d[1] for d in data])
    return fig


def contacts_figure(logs: list[RunLog], labels: list[str], title: str) -> Figure | None:
    """Normal force per foot [N] with the QP's minimum, and cumulative slip per foot [mm].
    The normal force is along the ground's normal (``contact_normal_force``; a log from
    before terrain has the world z part, the same on flat ground)."""
    pairs = logs_with(logs, labels, "contact_force")
    if not pairs:
        return None
    fig, axes = panel_grid(2, len(pairs), 1.0 + 3.8 * len(pairs), 5.2, sharey="row")
    for col, (log, label) in enumerate(pairs):
        normal = log.arrays.get("contact_normal_force")
        if normal is None:
            normal = log.contact_force[:, :, 2]
        for i, foot in enumerate(foot_names(log, log.contact_force.shape[1])):
            axes[0, col].plot(log.t, normal[:len(log.t), i], color=f"C{i}", lw=0.9,
                              label=foot)
            axes[1, col].plot(log.t, 1e3 * log.slip[:, i], color=f"C{i}", lw=0.9, label=foot)
        wbc = (log.scenario.get("controller") or {}).get("wbc") or {}
        if allocator_of(log) == "qp_wbc" and "min_normal_force" in wbc:
            line = axes[0, col].axhline(wbc["min_normal_force"], color="k", ls="--", lw=0.9,
                                        label=f"QP min normal {wbc['min_normal_force']:g} N")
            line.set_gid("min_normal")
        axes[0, col].set_title(f"normal force per foot: {label}", fontsize=8.5)
        axes[1, col].set_title(f"cumulative slip per foot: {label}", fontsize=8.5)
    axes[0, 0].set_ylabel("normal force $f_n$ [N]")
    axes[1, 0].set_ylabel("slip [mm]")
    for ax in axes[:, -1]:
        ax.legend(**LEGEND)
    finish_axes(axes)
    figure_title(fig, "contacts", title, [p[0] for p in pairs], [p[1] for p in pairs])
    return fig


FIGURES: dict[str, Callable[[list[RunLog], list[str], str], Figure | None]] = {
    "error": error_figure, "efforts": efforts_figure, "sigma": sigma_figure,
    "push": push_figure, "qp": qp_figure, "contacts": contacts_figure, "gait": gait_figure,
    "path": path_figure}
"""Figure kind -> builder; a builder returns None when the runs have nothing to show."""


def build_figures(logs: list[RunLog], title: str, names: list[str] | None = None
                  ) -> dict[str, Figure]:
    """The figures of :data:`FIGURES` that have data, unsaved (``names``: one legend name
    per log, default ``"NAME @ ALLOCATOR"``)."""
    if not logs:
        raise ValueError("build_figures needs at least one log")
    labels = names or [controller_label(log) for log in logs]
    figures = {kind: build(logs, labels, title) for kind, build in FIGURES.items()}
    return {kind: fig for kind, fig in figures.items() if fig is not None}


def run_figures(logs: list[RunLog], out_dir: Path, title: str,
                names: list[str] | None = None) -> list[Path]:
    """Write ``<scenario>-<kind>.png`` into ``out_dir`` for every figure with data."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = check_name("scenario.name", logs[0].scenario.get("name") or "run") if logs \
        else "run"  # a name read from a log file: a plain name, never a path
    paths = []
    for kind, fig in build_figures(logs, title, names).items():
        path = out_dir / f"{stem}-{kind}.png"
        fig.savefig(path, dpi=DPI)
        paths.append(path)
    return paths


__all__ = ["FIGURES", "build_figures", "run_figures"]
