"""Running scenarios into an output folder, and the tables the CLI and README print."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from scenarios import build
from scenarios.build import load_scenario
from scenarios.checks import controller_reports
from scenarios.config import Scenario
from scenarios.figures import run_figures
from scenarios.files import resolve_relative_paths
from scenarios.log import RunLog
from scenarios.metrics import compute_metrics
from scenarios.output import OutputFolder, safe_stem
from scenarios.plots import tracking_figure
from scenarios.runner import simulate
from scenarios.schema import from_dict
from scenarios.toml_out import scenario_to_toml


@dataclass(frozen=True)
class ScenarioResult:
    """What :func:`run_scenario` wrote.

    Attributes:
        metrics: controller name -> metrics dict (as in ``metrics.json``).
        logs: controller name -> its log.
        figure: path of the PNG.
        messages: one line per run that stopped early (diverged, fell, or ``error``: its
            controller or allocator raised).
        warnings: metrics left empty because they would mislead (not a failure).
    """

    metrics: dict[str, dict]
    logs: dict[str, RunLog]
    figure: Path
    messages: list[str]
    warnings: list[str] = field(default_factory=list)


def run_scenario(s: Scenario, controllers: list[str], out: Path, key: str = "controllers",
                 publish: bool = True, progress: bool = False, legged_loop: bool = False
                 ) -> ScenarioResult:
    """Simulate every controller, then write npz files, metrics.json and the figure.

    With ``publish`` (the default) everything appears in ``out`` at once
    (:class:`scenarios.output.OutputFolder`); without it the files go straight into
    ``out``, which must then be inside a folder being published (``l1wbc paper``).
    ``key`` names where ``controllers`` came from in error messages. ``progress`` draws a
    bar per controller on a terminal's stderr (simulated time, its rate and the time
    left), from :data:`PROGRESS_DELAY_S` into a run. ``legged_loop``: ``checks.json``
    carries a standing legged robot's closed-loop check (else "computed by l1wbc check").
    """
    build.check_runnable(s, controllers, key=key)  # bad input fails before any run
    if not publish:
        return _write_run(s, controllers, Path(out), progress, legged_loop)
    with OutputFolder(out, {"scenario": s.name, "controllers": list(controllers)}) as folder:
        result = _write_run(s, controllers, folder, progress, legged_loop)
    final = Path(out)
    return replace(result, figure=final / result.figure.name)


RESOLVED_COMMENT = ("The resolved scenario of this run (every key), written by l1wbc.\n"
                    "Rerun it with: l1wbc run scenario.toml --out <new folder>")


PROGRESS_DELAY_S = 2.0
"""A run's progress bar appears only once it has taken this long [s, wall clock]."""


def _write_run(s: Scenario, controllers: list[str], out: Path,
               progress: bool = False, legged_loop: bool = False) -> ScenarioResult:
    out.mkdir(parents=True, exist_ok=True)
    logs, metrics, messages, warnings = {}, {}, [], []
    for name in controllers:
        if progress:
            log = _simulate_with_bar(s, name)
        else:
            log = simulate(s, name)
        log.save(out / f"{safe_stem(name)}.npz")
        logs[name] = log
        metrics[name] = compute_metrics(log)
        if log.status != "ok":
            messages.append(log.message)
        warnings += [f"{name}: {w}" for w in metrics[name].get("warnings", [])]
    (out / "metrics.json").write_text(to_json(metrics))
    ran = replace(s, controllers=list(controllers))
    raw = ran.to_dict()
    resolve_relative_paths(raw, Path.cwd(), written=True)  # paths given on the command line
    ran = from_dict(Scenario, raw)
    (out / "scenario.json").write_text(json.dumps(raw, indent=2))
    (out / "scenario.toml").write_text(scenario_to_toml(ran, comment=RESOLVED_COMMENT))
    reports = controller_reports(s, controllers, delay=False, legged_loop=legged_loop)
    checks = {name: rep.to_dict() for name, rep in reports.items()}
    (out / "checks.json").write_text(to_json(checks))
    figure = tracking_figure(list(logs.values()), f"{s.name}: {s.description}",
                             out / f"{s.name}.png")
    run_figures(list(logs.values()), out, f"{s.name}: {s.description}")
    return ScenarioResult(metrics=metrics, logs=logs, figure=figure, messages=messages,
                          warnings=warnings)


def _simulate_with_bar(s: Scenario, name: str):
    """:func:`simulate` with a tqdm bar in simulated seconds (shown on a terminal only,
    after :data:`PROGRESS_DELAY_S`; it leaves no line behind)."""
    from tqdm import tqdm

    bar_format = "{desc}: {n:.2f}/{total:.2f} s simulated [{elapsed}<{remaining}, {rate_fmt}]"
    with tqdm(total=round(s.duration, 6), unit="s", desc=f"{s.name} {name}",
              delay=PROGRESS_DELAY_S, leave=False, disable=None,
              bar_format=bar_format) as bar:
        def advance(t: float) -> None:
            bar.update(round(t, 6) - bar.n)

        return simulate(s, name, advance)


def to_json(data: object) -> str:
    """Strict JSON: NaN and infinities (undefined metrics) become null."""

    def clean(x: object) -> object:
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x

    return json.dumps(clean(data), indent=2, allow_nan=False)


def noise_study(out: Path, overrides: list[str] | tuple[str, ...] = ()) -> dict[str, dict]:
    """L1+PD under 0.1 mm position noise with D(s) = 1/s and with relative degree 2
    (``overrides`` apply first, as ``l1wbc paper --set`` does for the figures).

    Writes, like every scenario, one npz per variant, ``metrics.json`` and a figure into
    ``out`` (which must be inside a folder being published)."""
    variants = {
        "pd": ("pd", []),
        "l1pd, D = 1/s": ("l1pd", ["controller.l1.filter=integrator"]),
        "l1pd, D = w_f/(s(s+w_f))": ("l1pd", ["controller.l1.filter=second_order"]),
    }
    result, logs = {}, []
    for label, (controller, variant) in variants.items():
        s = load_scenario("paper-noise", [*overrides, *variant])
        log = simulate(s, controller)
        folder = Path(out)
        folder.mkdir(parents=True, exist_ok=True)
        log.save(folder / f"{controller}_{s.controller.l1.filter}.npz")
        result[label] = compute_metrics(log) | {"filter": s.controller.l1.filter,
                                                 "filter_bandwidth": build.filter_bandwidth(s)}
        logs.append(replace(log, controller=label))
    (Path(out) / "metrics.json").write_text(to_json(result))
    tracking_figure(logs, "paper-noise: 0.1 mm position noise; pd, l1pd with D = 1/s, "
                    "l1pd with D = w_f/(s(s+w_f))", Path(out) / "paper-noise.png")
    run_figures(logs, Path(out), "paper-noise: 0.1 mm position noise")
    return result


# --- tables ------------------------------------------------------------------------------

def _num(x: float | None, digits: int) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


_COLUMNS = (
    ("rms [mm]", lambda m: f"{m['rms_error_mm']:.2f}"),
    ("max [mm]", lambda m: f"{m['max_error_mm']:.2f}"),
    ("ss x [mm]", lambda m: _num(m["ss_error_mm"][0], 2)),
    ("ss z [mm]", lambda m: _num(m["ss_error_mm"][1], 2)),
    ("peak F_b [N]", lambda m: f"{m['peak_effort'][0]:.1f}"),
    ("peak tau [Nm]", lambda m: f"{m['peak_effort'][1]:.1f}"),
    ("settle after ramp [s]",
     lambda m: "-" if m["settle_time_s"] is None else f"{m['settle_time_s']:.2f}"),
    ("status", lambda m: m["status"]),
)


def _opt(m: dict, key: str, digits: int) -> str:
    value = m.get(key)
    return "-" if value is None else _num(float(value), digits)


_COLUMNS_3D = (
    ("rms [mm]", lambda m: f"{m['rms_error_mm']:.2f}"),
    ("max [mm]", lambda m: f"{m['max_error_mm']:.2f}"),
    ("ss [mm]", lambda m: _opt(m, "ss_error_norm_mm", 2)),
    ("settle after ramp [s]",
     lambda m: "-" if m["settle_time_s"] is None else f"{m['settle_time_s']:.2f}"),
    ("peak effort [% limit]", lambda m: f"{100 * m['peak_effort_ratio']:.0f}"),
    ("trunk tilt rms [deg]", lambda m: _opt(m, "trunk_orientation_rms_deg", 2)),
    ("min f_n [N]", lambda m: _opt(m, "min_normal_force_n", 1)),
    ("cone viol.", lambda m: str(m.get("friction_violations", "-"))),
    ("slip [mm]", lambda m: _opt(m, "max_slip_mm", 2)),
    ("QP fail", lambda m: str(m.get("qp_failures", "-"))),
    ("status", lambda m: m["status"]),
)
"""Columns for robots from URDF (3-D task, named actuators, contacts)."""


def _columns(summary: dict[str, dict[str, dict]]) -> tuple:
    planar = all(m.get("axes", ["x", "z"]) == ["x", "z"] for per in summary.values()
                 for m in per.values())
    return _COLUMNS if planar else _COLUMNS_3D


def _rows(summary: dict[str, dict[str, dict]]) -> list[list[str]]:
    columns = _columns(summary)
    return [[scenario, controller] + [fmt(m) for _, fmt in columns]
            for scenario, per in summary.items() for controller, m in per.items()]


TABLE_LEGEND = (
    "rms/max: Euclidean tool error over the run; ss: steady-state error, mean |error| over "
    "the last 2 s of the run (empty if that window starts before the command ends); settle "
    "after ramp: time from the END of the command ramp until the error stays within 5 mm "
    "('-': never, or less than 1 s before the run ends)")
"""What the columns mean; printed under every table."""


def metrics_table(summary: dict[str, dict[str, dict]]) -> str:
    """Aligned plain-text table: scenario x controller x metrics (the legend follows it)."""
    header = ["scenario", "controller"] + [name for name, _ in _columns(summary)]
    rows = [header] + _rows(summary)
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w)
                       in enumerate(zip(r, widths, strict=True))) for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines) + "\n" + TABLE_LEGEND


def metrics_markdown(summary: dict[str, dict[str, dict]]) -> str:
    """The same table in Markdown (for the README)."""
    header = ["scenario", "controller"] + [name for name, _ in _columns(summary)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in _rows(summary)]
    return "\n".join(lines)


def _noise_rows(noise: dict[str, dict]) -> list[list[str]]:
    return [[label, f"{m['effort_std'][0]:.3f}", f"{m['effort_std'][1]:.4f}",
             f"{m['rms_error_mm']:.2f}", f"{m['ss_error_mm'][0]:.2f}",
             f"{m['ss_error_mm'][1]:.2f}"] for label, m in noise.items()]


_NOISE_HEADER = ["paper-noise (0.1 mm noise)", "std F_b [N]", "std tau [Nm]", "rms [mm]",
                 "ss x [mm]", "ss z [mm]"]


def noise_table(noise: dict[str, dict]) -> str:
    """Plain-text table of the measurement-noise study."""
    rows = [_NOISE_HEADER] + _noise_rows(noise)
    widths = [max(len(r[i]) for r in rows) for i in range(len(_NOISE_HEADER))]
    return "\n".join("  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths, strict=True)))
                     for r in rows)


def noise_markdown(noise: dict[str, dict]) -> str:
    """The noise study in Markdown."""
    lines = ["| " + " | ".join(_NOISE_HEADER) + " |", "|" + "---|" * len(_NOISE_HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in _noise_rows(noise)]
    return "\n".join(lines)


# --- the contact-plant cross-check ---------------------------------------------------------

_CROSS_HEADER = ["scenario", "controller", "plant", "rms [mm]", "max [mm]", "ss [mm]",
                 "trunk height rms [mm]", "trunk tilt rms [deg]", "min f_n [N]", "slip [mm]",
                 "status"]


def _cross_rows(crosscheck: dict[str, dict[str, dict[str, dict]]]) -> list[list[str]]:
    rows = []
    for scenario, plants in crosscheck.items():
        controllers = next(iter(plants.values())).keys()
        for controller in controllers:
            for plant, per in plants.items():
                m = per[controller]
                rows.append([scenario, controller, plant, f"{m['rms_error_mm']:.2f}",
                             f"{m['max_error_mm']:.2f}", _opt(m, "ss_error_norm_mm", 2),
                             _opt(m, "trunk_height_rms_mm", 1),
                             _opt(m, "trunk_orientation_rms_deg", 2),
                             _opt(m, "min_normal_force_n", 1), _opt(m, "max_slip_mm", 2),
                             m.get("status", "")])
    return rows


def crosscheck_table(crosscheck: dict[str, dict[str, dict[str, dict]]]) -> str:
    """The same scenarios on both contact plants, side by side (plain text)."""
    rows = [_CROSS_HEADER] + _cross_rows(crosscheck)
    widths = [max(len(r[i]) for r in rows) for i in range(len(_CROSS_HEADER))]
    return "\n".join("  ".join(c.ljust(w) if i < 3 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths, strict=True)))
                     for r in rows)


def crosscheck_markdown(crosscheck: dict[str, dict[str, dict[str, dict]]]) -> str:
    """The cross-check table in Markdown."""
    if not crosscheck:
        return ""
    lines = ["| " + " | ".join(_CROSS_HEADER) + " |", "|" + "---|" * len(_CROSS_HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in _cross_rows(crosscheck)]
    return "\n".join(lines)
