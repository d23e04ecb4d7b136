"""Running scenarios into an output folder, and the tables the CLI and README print."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from scenarios import build
from scenarios.build import load_scenario
from scenarios.checks import controller_reports
from scenarios.config import Scenario
from scenarios.log import RunLog
from scenarios.metrics import compute_metrics
from scenarios.plots import tracking_figure
from scenarios.runner import simulate


@dataclass(frozen=True)
class ScenarioResult:
    """What :func:`run_scenario` wrote.

    Attributes:
        metrics: controller name -> metrics dict (as in ``metrics.json``).
        logs: controller name -> its log.
        figure: path of the PNG.
        messages: one line per run that stopped early (divergence).
    """

    metrics: dict[str, dict]
    logs: dict[str, RunLog]
    figure: Path
    messages: list[str]


def run_scenario(s: Scenario, controllers: list[str], out: Path) -> ScenarioResult:
    """Simulate every controller, then write npz files, metrics.json and the figure."""
    build.check_runnable(s, controllers)  # bad input fails before any run
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    logs, metrics, messages = {}, {}, []
    for name in controllers:
        log = simulate(s, name)
        log.save(out / f"{name}.npz")
        logs[name] = log
        metrics[name] = compute_metrics(log)
        if log.status != "ok":
            messages.append(log.message)
    (out / "metrics.json").write_text(to_json(metrics))
    (out / "scenario.json").write_text(json.dumps(s.to_dict(), indent=2))
    checks = {name: rep.to_dict() for name, rep in controller_reports(s, controllers).items()}
    (out / "checks.json").write_text(json.dumps(checks, indent=2))
    figure = tracking_figure(list(logs.values()), f"{s.name}: {s.description}",
                             out / f"{s.name}.png")
    return ScenarioResult(metrics=metrics, logs=logs, figure=figure, messages=messages)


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
    (``overrides`` apply first, as ``l1wbc paper --set`` does for the figures)."""
    variants = {
        "pd": ("pd", []),
        "l1pd, D = 1/s": ("l1pd", ["controller.l1.filter=integrator"]),
        "l1pd, D = w_f/(s(s+w_f))": ("l1pd", ["controller.l1.filter=second_order"]),
    }
    result = {}
    for label, (controller, variant) in variants.items():
        s = load_scenario("paper-noise", [*overrides, *variant])
        log = simulate(s, controller)
        folder = Path(out)
        folder.mkdir(parents=True, exist_ok=True)
        log.save(folder / f"{controller}_{s.controller.l1.filter}.npz")
        result[label] = compute_metrics(log) | {"filter": s.controller.l1.filter,
                                                 "filter_bandwidth": build.filter_bandwidth(s)}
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
    ("settle [s]", lambda m: "-" if m["settle_time_s"] is None else f"{m['settle_time_s']:.2f}"),
    ("status", lambda m: m["status"]),
)


def _rows(summary: dict[str, dict[str, dict]]) -> list[list[str]]:
    return [[scenario, controller] + [fmt(m) for _, fmt in _COLUMNS]
            for scenario, per in summary.items() for controller, m in per.items()]


def metrics_table(summary: dict[str, dict[str, dict]]) -> str:
    """Aligned plain-text table: scenario x controller x metrics."""
    header = ["scenario", "controller"] + [name for name, _ in _COLUMNS]
    rows = [header] + _rows(summary)
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w)
                       in enumerate(zip(r, widths, strict=True))) for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)


def metrics_markdown(summary: dict[str, dict[str, dict]]) -> str:
    """The same table in Markdown (for the README)."""
    header = ["scenario", "controller"] + [name for name, _ in _COLUMNS]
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
