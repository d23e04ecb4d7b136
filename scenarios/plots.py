"""Figures in the paper's style: the tool position per task axis against the command, one
panel per controller; and the naming and data helpers every run figure shares.

Importing this module does not import matplotlib: the figure functions import it when they
draw, and draw on a :class:`matplotlib.figure.Figure` of their own (the Agg canvas, no
pyplot state, no backend switch in the caller's process).
"""

from __future__ import annotations

import textwrap
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from scenarios.log import RunLog

if TYPE_CHECKING:
    from matplotlib.figure import Figure

AXIS_COLORS = {"x": "C0", "y": "C2", "z": "C3"}
LEG_PREFIXES = ("FL_", "FR_", "RL_", "RR_")
"""Actuator-name prefixes of a quadruped's legs."""
QP_ARRAYS = ("qp_solve_us", "qp_iterations", "qp_fallback")
"""Per-tick allocator diagnostics a saved log may carry (see :func:`qp_arrays`)."""
TITLES = {"pd": "Cartesian PD", "l1": "L1 adaptive", "l1pd": "L1 + Cartesian PD",
          "l1pd_ff": "L1 + PD + K_g r"}
LEGEND = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False,
              borderaxespad=0.0)
"""Legend placement: right of the axes, never over the data."""
MIN_WIDTH = 8.0
"""Narrowest run figure [in], so that titles and outside legends keep room."""


def new_figure(**kwargs: object) -> Figure:
    """A Figure on the Agg canvas (``kwargs`` as for :class:`~matplotlib.figure.Figure`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def panel_grid(rows: int, cols: int, width: float, height: float, **kwargs: object
               ) -> tuple[Figure, np.ndarray]:
    """A constrained-layout Figure of ``rows`` x ``cols`` panels sharing the time axis
    (``width``, ``height`` [in], the width at least :data:`MIN_WIDTH`; ``kwargs`` as for
    ``Figure.subplots``)."""
    fig = new_figure(figsize=(max(width, MIN_WIDTH), height), layout="constrained")
    return fig, fig.subplots(rows, cols, squeeze=False, sharex=True, **kwargs)


def figure_title(fig: Figure, kind: str, title: str, logs: list[RunLog], labels: list[str]
                 ) -> None:
    """The run figure's title: the scenario's ``title`` wrapped to the figure's width, then
    the figure ``kind``, the allocators the ``logs`` used and the controllers' ``labels``."""
    width = int(fig.get_figwidth() * 13)
    allocators = ", ".join(dict.fromkeys(allocator_of(log) for log in logs))
    head = textwrap.fill(f"{title}", width)
    fig.suptitle(f"{head}\n{kind} | allocator: {allocators} | " + ", ".join(labels),
                 fontsize=9)


def finish_axes(axes: np.ndarray) -> None:
    """Grid on every panel, the time label under the bottom row."""
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")


def logs_with(logs: list[RunLog], labels: list[str], array: str
              ) -> list[tuple[RunLog, str]]:
    """The (log, label) pairs whose log carries ``array`` and has at least one tick."""
    return [(log, label) for log, label in zip(logs, labels, strict=True)
            if array in log.arrays and len(log.t)]


def foot_names(log: RunLog, count: int) -> list[str]:
    """The log's ``count`` contact names (``meta["contacts"]``), ``foot i`` where unnamed."""
    feet = list(log.meta.get("contacts") or [])[:count]
    return feet + [f"foot {i}" for i in range(len(feet), count)]


def allocator_of(log: RunLog) -> str:
    """The allocator a run used: ``ALLOCATOR`` of a ``NAME@ALLOCATOR`` controller spec,
    else the scenario's ``controller.allocator`` (``"?"`` when neither says)."""
    allocator = log.controller.partition("@")[2] or str(
        (log.scenario.get("controller") or {}).get("allocator", "?"))
    module, colon, cls = allocator.rpartition(":")  # a plug-in: "dir/my.py:Cls" -> "my.py:Cls"
    return f"{Path(module).name}:{cls}" if colon and "/" in module else allocator


def controller_label(log: RunLog) -> str:
    """``"NAME @ ALLOCATOR"``, the allocator always spelled out, plus a stopped run's status."""
    base = log.controller.partition("@")[0]
    label = f"{base} @ {allocator_of(log)}"
    return label if log.status == "ok" else f"{label} ({log.status})"


def effort_limits(log: RunLog) -> np.ndarray:
    """Per-actuator limits [N, N m] the plant enforced: ``plant.effort_limit`` of the
    scenario when set (the log's meta gives the controller model's, infinite for the paper
    robot), else ``meta["effort_limit"]``; infinite where unknown."""
    na = log.tau.shape[1]
    for limit in ((log.scenario.get("plant") or {}).get("effort_limit"),
                  log.meta.get("effort_limit")):
        if limit is not None and len(limit) == na:
            return np.array([np.inf if x is None else x for x in limit], float)
    return np.full(na, np.inf)


def actuator_names(log: RunLog) -> list[str]:
    """``meta["actuators"]``, or ``tau[i]`` when the log does not name them."""
    names = list(log.meta.get("actuators") or [])
    return names if len(names) == log.tau.shape[1] else [f"tau[{i}]"
                                                        for i in range(log.tau.shape[1])]


def actuator_groups(names: list[str]) -> dict[str, list[int]]:
    """Joint groups by name: ``legs`` (FL_/FR_/RL_/RR_), ``rail`` (the Z1 rail's root
    joint or a name with "rail"), ``arm`` (the rest); empty groups dropped, the others in
    the order of their first actuator."""
    groups: dict[str, list[int]] = {"legs": [], "arm": [], "rail": []}
    for i, name in enumerate(names):
        if name.startswith(LEG_PREFIXES):
            groups["legs"].append(i)
        elif name == "root_joint" or "rail" in name:
            groups["rail"].append(i)
        else:
            groups["arm"].append(i)
    return dict(sorted(((g, idx) for g, idx in groups.items() if idx), key=lambda p: p[1][0]))


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of consecutive True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def qp_arrays(qp_info: list[dict]) -> dict[str, np.ndarray]:
    """Per-tick allocator diagnostics as arrays for :meth:`RunLog.save`: ``qp_solve_us``
    (solve time [us], NaN if unknown), ``qp_iterations`` (NaN if unknown), ``qp_fallback``
    (bool: the QP failed and the fallback mapping was used), and for the whole-body QP
    ``qp_contact_force`` (T, the forces' size) [N, world], its solution's contact forces,
    and on shaped ground ``trunk_reference`` (T, 6) [m, rad], the trunk's reference pose
    (NaN where a tick has none)."""
    def number(info: dict, key: str, scale: float = 1.0) -> float:
        value = info.get(key)
        return float(value) * scale if isinstance(value, int | float) else np.nan

    out = {"qp_solve_us": np.array([number(i, "solve_time_s", 1e6) for i in qp_info], float),
           "qp_iterations": np.array([number(i, "iterations") for i in qp_info], float),
           "qp_fallback": np.array([bool(i.get("fallback", False)) for i in qp_info], bool)}
    sizes = {len(i["contact_forces"]) for i in qp_info if "contact_forces" in i}
    if len(sizes) == 1:  # the whole-body QP's contact forces (NaN on a fallback tick)
        size = sizes.pop()
        out["qp_contact_force"] = np.array([i.get("contact_forces", np.full(size, np.nan))
                                            for i in qp_info], float)
    if any("trunk_reference" in i for i in qp_info):
        out["trunk_reference"] = np.array([i.get("trunk_reference", np.full(6, np.nan))
                                           for i in qp_info], float)
    return out


def qp_series(log: RunLog) -> dict[str, np.ndarray] | None:
    """The run's per-tick QP diagnostics (``log.qp_info`` in memory first, else the arrays a
    saved log carries), cut to the log's ticks; None when the allocator reports none."""
    if log.qp_info:
        series = qp_arrays(log.qp_info)
    elif all(name in log.arrays for name in QP_ARRAYS):
        series = {name: np.asarray(log.arrays[name]) for name in QP_ARRAYS}
    else:
        return None
    n = min(len(log.t), *(len(a) for a in series.values()))
    return {name: a[:n] for name, a in series.items()} if n else None


def running_median(x: np.ndarray, window: int) -> np.ndarray:
    """Centered running median of ``x`` over ``window`` (odd) samples; NaN-aware, same
    length as ``x``."""
    if len(x) < window:
        return x
    padded = np.pad(x, window // 2, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, window)
    with warnings.catch_warnings():  # an all-NaN window (no timing) stays NaN, silently
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(windows, axis=1)


def tracking_figure(logs: list[RunLog], title: str, path: str | Path,
                    names: list[str] | None = None) -> Path:
    """Write a PNG with x_e(t), z_e(t) and their commands for each controller (panel
    titles: ``names``, else each controller's name)."""
    fig = new_figure(figsize=(4.6 * len(logs), 3.6))
    axes = fig.subplots(1, len(logs), sharey=True, squeeze=False)
    for k, (ax, log) in enumerate(zip(axes[0], logs, strict=True)):
        t, ee, r = log.t, log.ee, log.r
        for i, (axis, world) in enumerate(zip(log.axes, log.axes_index, strict=True)):
            color = AXIS_COLORS[axis]
            ax.plot(t, ee[:, world], color=color, label=f"${axis}_e$")
            ax.plot(t, r[:, i], color=color, ls="--", lw=1.0, label=f"$r_{axis}$")
        base, _, allocator = log.controller.partition("@")
        name = TITLES.get(base, base) + (f" ({allocator})" if allocator else "")
        if names is not None:
            name = names[k]
        if log.status != "ok":
            name += f" ({log.status})"
        ax.set_title(name)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("end-effector position [m]")
    axes[0][-1].legend(loc="center right", fontsize=8)
    fig.suptitle(textwrap.fill(title, width=int(58 * len(logs)) + 20), fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path
