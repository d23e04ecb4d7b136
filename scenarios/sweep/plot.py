"""``l1wbc sweep-plot``: heatmaps (two axes) or curves (one axis) of any metric, per controller.

The metric of a cell / point is the median over the rows whose status is ``"ok"``
(other axes, if any, are folded into that median and named in the title). Heatmaps share
one colour scale across controllers; curve panels each scale their own y axis. Rows that
diverged, timed out or failed are never averaged in: a heatmap cell where every row
failed is left blank and crossed, one where some failed is marked with a dot and their
count, and a curve marks the failed x values with a red cross at the top of its panel.

Axes, colour bars and titles name scenario keys and metrics by a human name and unit
(:func:`axis_label`, :func:`metric_label`: "true object mass [kg]", "RMS tool error
[mm]"), from the tables :data:`AXIS_LABELS` and :data:`METRIC_LABELS`.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import LogNorm, Normalize  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.transforms import blended_transform_factory  # noqa: E402

from scenarios.config import Scenario  # noqa: E402
from scenarios.output import check_file_destination  # noqa: E402
from scenarios.schema import ScenarioError  # noqa: E402
from scenarios.sweep.store import read_manifest, read_results  # noqa: E402
from scenarios.sweep.worker import TASK_AXIS_NAMES  # noqa: E402

NOT_METRICS = ("case_id", "controller", "status", "error", "wall_time_s")
LOG_RATIO = 20.0
"""Colour / y scales turn logarithmic when the plotted values span more than this factor."""


def plot_sweep(out: Path, metric: str = "rms_error_mm", x: str | None = None,
               y: str | None = None, path: Path | None = None) -> Path:
    """Draw ``metric`` of the sweep in ``out`` to a PNG and return its path."""
    out = Path(out)
    manifest = read_manifest(out)
    frame = read_results(out)
    if frame.empty:
        raise ScenarioError("DIR", str(out), "holds no result rows yet")
    given = path is not None
    path = Path(path) if given else out / f"sweep_{metric}.png"
    check_file_destination(path, "--png" if given else "DIR")  # before any drawing
    if path.suffix.lower() != ".png":  # savefig would pick a format from it, or add .png
        raise ScenarioError("--png", str(path), "must name a .png file")
    fig = sweep_figure(frame, manifest, metric, x, y)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def sweep_figure(frame: pd.DataFrame, manifest: dict, metric: str = "rms_error_mm",
                 x: str | None = None, y: str | None = None) -> Figure:
    """The figure of ``metric`` over the result rows ``frame`` of the sweep ``manifest``
    (``name``, ``controllers`` and ``axes`` as in ``sweep.json``); the caller closes it.

    Axes, colour bar and title name keys and metrics by :func:`axis_label` and
    :func:`metric_label` (human name and unit), not by their raw keys.
    """
    axes = {a["key"]: a for a in manifest["axes"]}
    metrics = [c for c in frame.columns if c not in NOT_METRICS and c not in axes]
    if metric not in metrics:
        raise ScenarioError("--metric", metric, f"is not a metric of this sweep (metrics: "
                            f"{', '.join(metrics)})")
    for flag, key in (("--x", x), ("--y", y)):
        if key is not None and key not in axes:
            raise ScenarioError(flag, key, f"is not an axis of this sweep (axes: "
                                f"{', '.join(axes) or 'none'})")
    if x is not None and x == y:
        raise ScenarioError("--y", y, "is the --x axis too: a heatmap needs two axes")
    x, y, group = _choose(axes, x, y)
    folded = [k for k in axes if k not in (x, y, group)]
    controllers = [c for c in manifest["controllers"] if c in set(frame["controller"])]
    fig, panels = plt.subplots(1, len(controllers), figsize=(4.6 * len(controllers) + 0.8,
                               4.0), squeeze=False, constrained_layout=True)
    rows = {c: frame[frame["controller"] == c] for c in controllers}
    if y is not None:
        _heatmaps(fig, panels[0], rows, metric, x, y)
    else:
        _curves(panels[0], rows, metric, x, group, axes[x].get("scale") == "log")
    title = f"{manifest['name']}: {metric_label(metric)}"
    if folded:
        title += f" (median over {', '.join(axis_label(k) for k in folded)})"
    fig.suptitle(title, fontsize=10)
    return fig


def _choose(axes: dict, x: str | None, y: str | None) -> tuple[str, str | None, str | None]:
    numeric = [k for k, a in axes.items() if a["kind"] in ("float", "int")]
    if x is None:
        if not numeric:
            raise ScenarioError("--x", None, "no numeric axis to plot against")
        x = numeric[0]
        if y is None and len(numeric) > 1:
            y = numeric[1]
    if y is not None:
        return x, y, None
    others = [k for k in axes if k != x]
    return x, None, (others[0] if others else None)


def _heatmaps(fig, panels, rows: dict[str, pd.DataFrame], metric: str, x: str, y: str) -> None:
    xs = sorted(set().union(*(set(r[x]) for r in rows.values())))
    ys = sorted(set().union(*(set(r[y]) for r in rows.values())))
    grids = {c: _grid(r, metric, x, y, xs, ys) for c, r in rows.items()}
    values = np.concatenate([g[0][np.isfinite(g[0])] for g in grids.values()])
    norm = _norm(values)
    image, size = None, max(4.0, min(12.0, 150.0 / max(len(xs), len(ys))))
    for ax, (name, (value, failed, total)) in zip(panels, grids.items(), strict=True):
        ax.set_facecolor("#dddddd")
        image = ax.imshow(np.ma.masked_invalid(value), origin="lower", aspect="auto",
                          cmap="viridis", norm=norm)
        for (j, i), v in np.ndenumerate(value):
            if failed[j, i] and failed[j, i] == total[j, i]:
                ax.plot(i, j, marker="x", color="red", markersize=size, mew=2)
            elif failed[j, i]:
                ax.plot(i, j, marker="o", color="red", markersize=size / 2)
                ax.text(i, j - 0.3, f"{failed[j, i]}/{total[j, i]}", color="red",
                        ha="center", va="center", fontsize=6)
            elif np.isfinite(v) and len(xs) * len(ys) <= 80:
                ax.text(i, j, f"{v:.3g}", color="black" if norm(v) > 0.6 else "white",
                        ha="center", va="center", fontsize=6)
        ax.set_xticks(range(len(xs)), [_label(v) for v in xs], fontsize=7, rotation=45)
        ax.set_yticks(range(len(ys)), [_label(v) for v in ys], fontsize=7)
        ax.set_xlabel(axis_label(x))
        ax.set_ylabel(axis_label(y))
        ax.set_title(f"{name}  (red x: all diverged/failed)", fontsize=9)
    if image is not None:
        fig.colorbar(image, ax=list(panels), label=metric_label(metric), shrink=0.9)


def _grid(rows: pd.DataFrame, metric: str, x: str, y: str, xs: list, ys: list
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    value = np.full((len(ys), len(xs)), np.nan)
    failed = np.zeros((len(ys), len(xs)), int)
    total = np.zeros((len(ys), len(xs)), int)
    for (xv, yv), cell in rows.groupby([x, y]):
        i, j = xs.index(xv), ys.index(yv)
        ok = cell[cell["status"] == "ok"][metric].astype(float)
        total[j, i] = len(cell)
        failed[j, i] = len(cell) - len(ok)
        if ok.notna().any():
            value[j, i] = float(ok.median())
    return value, failed, total


def _curves(panels, rows: dict[str, pd.DataFrame], metric: str, x: str, group: str | None,
            log_x: bool) -> None:
    finite = pd.concat(rows.values())
    finite = finite[finite["status"] == "ok"][metric].astype(float)
    log_y = bool(len(finite) and finite.min() > 0 and finite.max() / finite.min() > LOG_RATIO)
    for ax, (name, r) in zip(panels, rows.items(), strict=True):
        groups = [(None, r)] if group is None else list(r.groupby(group))
        marked = False
        for value, g in groups:
            ok = g[g["status"] == "ok"]
            curve = ok.groupby(x)[metric].median().sort_index()
            label = name if group is None else _legend(group, value)
            ax.plot(curve.index, curve.values, marker="o", markersize=3, label=label)
            bad = sorted(set(g.loc[g["status"] != "ok", x]))
            if bad:
                trans = blended_transform_factory(ax.transData, ax.transAxes)
                ax.plot(bad, [0.96] * len(bad), "x", color="red", markersize=8, mew=2,
                        transform=trans, label=None if marked else "diverged / failed")
                marked = True
        ax.set_xscale("log" if log_x else "linear")
        ax.set_yscale("log" if log_y else "linear")
        if not log_y:
            ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_xlabel(axis_label(x))
        ax.set_ylabel(metric_label(metric))
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)


def _norm(values: np.ndarray) -> Normalize:
    if len(values) == 0:
        return Normalize(0.0, 1.0)
    lo, hi = float(values.min()), float(values.max())
    if lo > 0 and hi / lo > LOG_RATIO:
        return LogNorm(lo, hi)
    return Normalize(lo, hi if hi > lo else lo + 1.0)


def _label(value) -> str:
    if isinstance(value, float):
        return f"{value:.3g}" if value == 0 or 1e-3 <= abs(value) < 1e4 else f"{value:.1e}"
    return str(value)


# --- names and units ---------------------------------------------------------------------

AXIS_LABELS: dict[str, tuple[str, str]] = {
    "duration": ("run duration", "s"),
    "plant.base_mass": ("base mass", "kg"),
    "plant.arm_mass": ("arm mass", "kg"),
    "plant.arm_length": ("arm length", "m"),
    "plant.arm_com_ratio": ("arm COM ratio l_a", "-"),
    "plant.object_mass": ("true object mass", "kg"),
    "plant.gravity": ("gravity", "m/s^2"),
    "plant.substeps": ("integrator substeps per control step", "-"),
    "plant.effort_limit": ("effort limit", "N, N m"),
    "plant.friction": ("ground friction coefficient", "-"),
    "initial.base_x": ("initial base position", "m"),
    "initial.theta_deg": ("initial arm angle", "deg"),
    "command.delta": ("command displacement", "m"),
    "command.t_start": ("ramp start", "s"),
    "command.t_end": ("ramp end", "s"),
    "disturbance.amplitude": ("push amplitude", "N"),
    "disturbance.frequency": ("push frequency", "Hz"),
    "disturbance.step_amplitude": ("step push", "N"),
    "disturbance.step_time": ("step push time", "s"),
    "disturbance.pulse_amplitude": ("shove", "N"),
    "disturbance.pulse_time": ("shove time", "s"),
    "disturbance.pulse_duration": ("shove duration", "s"),
    "disturbance.direction": ("push direction", "-"),
    "noise.position_std": ("position noise std", "m"),
    "noise.velocity_std": ("velocity noise std", "m/s"),
    "noise.seed": ("noise seed", "-"),
    "faults.sensor_delay_steps": ("sensor delay", "control steps"),
    "faults.actuator_delay_steps": ("actuator delay", "control steps"),
    "faults.dropout_probability": ("measurement dropout probability", "-"),
    "faults.seed": ("dropout seed", "-"),
    "controller.expected_mass": ("expected object mass", "kg"),
    "controller.control_period": ("control period", "s"),
    "controller.kpd": ("PD gains K_PD", "N/m, N s/m"),
    "controller.model_mass_error": ("model mass error (relative)", "-"),
    "controller.model_gravity_error": ("model gravity error (relative)", "-"),
    "controller.l1.a_m_block": ("A_m block", "1/s^2, 1/s"),
    "controller.l1.k": ("L1 filter gain K", "1/s"),
    "controller.l1.adaptation_period": ("L1 adaptation period T_s", "s"),
    "controller.l1.filter_bandwidth": ("L1 filter bandwidth w_f", "rad/s"),
    "controller.l1.omega_range": ("input-gain range omega", "-"),
    "controller.wbc.tool_weight": ("WBC tool-task weight", "-"),
    "controller.wbc.trunk_weight": ("WBC trunk-task weight", "-"),
    "controller.wbc.posture_weight": ("WBC posture-task weight", "-"),
    "controller.wbc.force_weight": ("WBC contact-force weight", "1/N^2"),
    "controller.wbc.effort_weight": ("WBC effort weight", "1/(N m)^2"),
    "controller.wbc.trunk_kp": ("WBC trunk stiffness kp", "1/s^2"),
    "controller.wbc.trunk_kd": ("WBC trunk damping kd", "1/s"),
    "controller.wbc.posture_kp": ("WBC posture stiffness kp", "1/s^2"),
    "controller.wbc.posture_kd": ("WBC posture damping kd", "1/s"),
    "controller.wbc.friction": ("WBC friction coefficient", "-"),
    "controller.wbc.min_normal_force": ("WBC min normal force", "N"),
    "controller.wbc.max_normal_force": ("WBC max normal force", "N"),
    "robot.tool_offset": ("tool offset", "m"),
    "trunk.height_amplitude": ("trunk sway height amplitude", "m"),
    "trunk.roll_amplitude_deg": ("trunk sway roll amplitude", "deg"),
    "trunk.pitch_amplitude_deg": ("trunk sway pitch amplitude", "deg"),
    "trunk.frequency": ("trunk sway frequency", "Hz"),
    "controller.wbc.swing_weight": ("swing-foot task weight", "-"),
    "controller.trunk.k": ("trunk L1 filter gain k", "1/s"),
    "controller.trunk.adaptation_period": ("trunk L1 adaptation period", "s"),
    "plant.trunk_load": ("trunk load", "kg"),
    "gait.period": ("gait period", "s"),
    "gait.duty_factor": ("duty factor", "-"),
    "gait.speed": ("walking speed", "m/s"),
    "gait.step_height": ("step height", "m"),
    "gait.start_time": ("stepping start", "s"),
    "gait.swing_kp": ("swing-foot stiffness", "1/s^2"),
    "gait.swing_kd": ("swing-foot damping", "1/s"),
    "gait.force_ramp": ("contact force ramp", "s"),
    "gait.mpc.horizon": ("force MPC horizon (steps)", "-"),
    "gait.mpc.step": ("force MPC step", "s"),
    "gait.mpc.tracking_weight": ("weight of the force plan in the QP", "1/N^2"),
    "gait.mpc.force_weight": ("force MPC force regularization", "1/N^2"),
    "gait.mpc.latency": ("force MPC latency (control ticks)", "-"),
    "terrain.start": ("terrain start", "m"),
    "terrain.blend": ("terrain blend length", "m"),
    "terrain.pitch_deg": ("slope pitch", "deg"),
    "terrain.roll_deg": ("slope roll", "deg"),
    "terrain.amplitude": ("terrain height (bumps) or step rise", "m"),
    "terrain.wavelength": ("bump wavelength or step run", "m"),
    "terrain.edge": ("step edge width", "m"),
    "terrain.count": ("number of steps", "-"),
    "terrain.seed": ("terrain seed", "-"),
    "terrain.extent": ("mapped terrain area", "m"),
    "terrain.resolution": ("height-field spacing", "m"),
}
"""Dotted scenario key -> (human name, unit) of a sweep axis; ``"-"`` is dimensionless.

It covers every numeric key of :class:`scenarios.config.Scenario` (and its list keys);
a key missing here is shown as the key with the unit its dataclass docstring gives."""

METRIC_LABELS: dict[str, tuple[str, str]] = {
    "rms_error_mm": ("RMS tool error", "mm"),
    "max_error_mm": ("max tool error", "mm"),
    "ss_error_norm_mm": ("steady-state error", "mm"),
    "settle_time_s": ("settle time after the ramp ends", "s"),
    "final_time_s": ("simulated time", "s"),
    "peak_effort_ratio": ("peak effort / limit", "-"),
    "qp_failures": ("QP failures", "control steps"),
    "qp_iterations": ("median QP iterations", "-"),
    "qp_solve_us_0": ("median QP solve time", "µs"),
    "qp_solve_us_1": ("p99 QP solve time", "µs"),
    "min_normal_force_n": ("min stance normal force", "N"),
    "friction_violations": ("friction-cone violations", "control steps"),
    "max_slip_mm": ("max foot slip", "mm"),
    "lift_offs": ("feet lifted off", "-"),
    "trunk_height_rms_mm": ("RMS trunk height error", "mm"),
    "trunk_orientation_rms_deg": ("RMS trunk tilt error", "deg"),
    "max_force_jump_n": ("largest one-tick jump of a commanded foot force", "N"),
    "max_force_jump_ratio": ("largest commanded foot-force jump / weight", "-"),
    "max_force_jump_time_s": ("time of the largest foot-force jump", "s"),
    "commanded_distance_m": ("commanded distance", "m"),
    "walked_distance_m": ("distance walked along the path", "m"),
    "distance_ratio": ("walked / commanded distance", "-"),
    "commanded_turn_deg": ("commanded turn", "deg"),
    "heading_error_deg": ("final heading error", "deg"),
    "max_path_error_mm": ("max distance to the commanded path", "mm"),
    "final_path_error_mm": ("final distance to the commanded path", "mm"),
    "speed_error_rms_m_s": ("RMS error of the cycle-mean speed", "m/s"),
}
"""Sweep result column -> (human name, unit) of the scalar metrics of
:func:`scenarios.metrics.compute_metrics` (as :func:`scenarios.sweep.worker.flatten_metrics`
names them)."""

PER_COLUMN_METRICS: dict[str, tuple[str, str, str]] = {
    "ss_error_mm": ("steady-state error", "task axis", "mm"),
    "peak_effort": ("peak |effort|", "actuator", "N or N m"),
    "effort_std": ("steady-state effort std", "actuator", "N or N m"),
    "stance_share": ("share of the ticks in stance", "foot", "-"),
}
"""List metrics, flattened to ``NAME_x``/``NAME_z`` or ``NAME_0``, ``NAME_1``... columns:
NAME -> (human name, what the suffix counts, unit)."""

UNIT_SYMBOLS = frozenset({"-", "kg", "g", "m", "mm", "s", "ms", "us", "µs", "N", "Hz", "rad",
                          "deg", "W", "J", "V", "A"})
"""What a ``[...]`` of a docstring may be made of to be read as a unit."""

METRIC_SUFFIX_UNITS = {"mm": "mm", "s": "s", "us": "µs", "n": "N", "deg": "deg"}
"""Unit of a metric missing from the tables above, from its name's last ``_part``."""


def with_unit(name: str, unit: str | None) -> str:
    """``"name [unit]"``, or ``name`` alone when the unit is unknown."""
    return f"{name} [{unit}]" if unit else name


def axis_label(key: str) -> str:
    """Human name and unit of the scenario key ``key``, e.g. ``"true object mass [kg]"``.

    A key missing from :data:`AXIS_LABELS` shows as itself with the unit its dataclass
    docstring gives (e.g. ``"plant.new_key [kg]"``), or alone when it gives none.
    """
    if key in AXIS_LABELS:
        return with_unit(*AXIS_LABELS[key])
    return with_unit(key, schema_unit(key))


def metric_label(metric: str) -> str:
    """Human name and unit of a sweep metric column, e.g. ``"RMS tool error [mm]"``."""
    if metric in METRIC_LABELS:
        return with_unit(*METRIC_LABELS[metric])
    base, _, suffix = metric.rpartition("_")
    if base in PER_COLUMN_METRICS:
        name, counts, unit = PER_COLUMN_METRICS[base]
        where = f" in {suffix}" if suffix in TASK_AXIS_NAMES else f", {counts} {suffix}"
        return with_unit(name + where, unit)
    return with_unit(metric, METRIC_SUFFIX_UNITS.get(suffix))


def schema_unit(key: str) -> str | None:
    """The unit of the scenario key ``key`` as its dataclass docstring states it (the
    ``[...]`` of its ``Attributes:`` entry), or None (unknown key, or no unit given)."""
    node: Any = Scenario
    *tables, leaf = key.split(".")
    for part in tables:
        node = typing.get_type_hints(node).get(part) if dataclasses.is_dataclass(node) else None
    if node is None or not dataclasses.is_dataclass(node):
        return None
    return docstring_units(node).get(leaf)


def docstring_units(cls: type) -> dict[str, str]:
    """Field -> unit of the dataclass ``cls``, read from its docstring's entries
    ``a, b: text [u1, u2]`` (the entry's first bracket of units, not of values such as
    ``[low, high]``; one unit per name when the counts match, else the whole bracket for
    every name); fields without one are left out."""
    doc = cls.__doc__ or ""
    if doc.startswith(f"{cls.__name__}("):  # dataclass's generated signature, no units
        return {}
    text = " ".join(doc.split())
    names = sorted((f.name for f in dataclasses.fields(cls)), key=len, reverse=True)
    field_re = "|".join(re.escape(n) for n in names)
    entry = re.compile(rf"(?<![\w.])((?:{field_re})(?:,\s*(?:{field_re}))*):")
    matches = list(entry.finditer(text))
    units: dict[str, str] = {}
    for i, match in enumerate(matches):
        segment = text[match.end():matches[i + 1].start() if i + 1 < len(matches) else None]
        brackets = [b.strip() for b in re.findall(r"\[([^\[\]]+)\]", segment) if _is_unit(b)]
        if not brackets:
            continue
        unit = brackets[0]
        keys = [n.strip() for n in match.group(1).split(",")]
        parts = [u.strip() for u in unit.split(",")]
        for j, name in enumerate(keys):
            units.setdefault(name, parts[j] if len(parts) == len(keys) > 1 else unit)
    return units


def _is_unit(text: str) -> bool:
    """True when ``text`` (a bracket's content) reads as units, e.g. ``N, N m`` or ``1/s^2``,
    not as values such as ``low, high`` or ``1000, 100``."""
    words = re.findall(r"[^\s,/^()*.\d]+", text)
    return bool(words) and all(w in UNIT_SYMBOLS for w in words)


def _legend(key: str, value: Any) -> str:
    """``"name = value unit"`` of one curve of a group axis."""
    name, unit = AXIS_LABELS.get(key, (key, schema_unit(key)))
    shown = _label(value)
    return f"{name} = {shown} {unit}" if unit and unit != "-" else f"{name} = {shown}"
