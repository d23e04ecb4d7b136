"""Compare two controllers on a built-in scenario through the Python API.

Loads ``paper-fig5`` (the tool's object mass doubled to 10 kg, the controllers still
assume 5 kg), overrides a few keys as ``--set`` would, runs Cartesian PD and L1 + PD,
prints their error metrics and plots the tool error norm of both::

    python examples/run_two_controllers.py --out figs/two_controllers.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure  # no pyplot: savefig renders with Agg, headless

from scenarios.build import load_scenario
from scenarios.figures import run_figures
from scenarios.metrics import compute_metrics
from scenarios.runner import simulate

CONTROLLERS = ("pd", "l1pd")  # any of pd, l1, l1pd, l1pd_ff (or NAME@ALLOCATOR)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-fig5", help="built-in name or TOML file")
    parser.add_argument("--out", type=Path, default=Path("two_controllers.png"))
    parser.add_argument("--duration", type=float, default=6.0,
                        help="run length [s]; >= command.t_end + 2 s for a steady-state error")
    args = parser.parse_args()

    # Overrides are "dotted.key=value" strings (values parsed as TOML), exactly like
    # `l1wbc run --set`; load_scenario type-checks them and validates the robot.
    scenario = load_scenario(args.scenario, [
        f"duration={args.duration}",
        "disturbance.amplitude=10.0",  # sinusoidal push on the base [N] ...
        "disturbance.frequency=1.0",  # ... at 1 Hz
    ])

    # One closed-loop rollout per controller; each RunLog holds per-tick arrays
    # (t [s], ee: tool position in world x, y, z [m], r: command per task axis [m], ...).
    logs = [simulate(scenario, name) for name in CONTROLLERS]

    # Metrics as `l1wbc run` stores them in metrics.json (errors in mm; the
    # steady-state error is the mean Euclidean error over the last 2 s).
    print(f"{'controller':<12}{'rms [mm]':>10}{'max [mm]':>10}{'ss [mm]':>10}  status")
    for log in logs:
        m = compute_metrics(log)
        print(f"{log.controller:<12}{m['rms_error_mm']:>10.2f}{m['max_error_mm']:>10.2f}"
              f"{m['ss_error_norm_mm']:>10.2f}  {m['status']}")

    # Our own figure: |p - r| over time. log.axes_index picks the world coordinates
    # of the task axes (x and z for the paper's planar robot) out of log.ee.
    fig = Figure(figsize=(7.0, 3.5), layout="constrained")
    ax = fig.subplots()
    for log in logs:
        error = log.ee[:, log.axes_index] - log.r
        ax.plot(log.t, 1e3 * np.linalg.norm(error, axis=1), lw=1.0, label=log.controller)
    d = scenario.disturbance
    ax.set(xlabel="time [s]", ylabel="tool error norm [mm]")
    ax.set_title(f"{scenario.name}: push {d.amplitude:g} N at {d.frequency:g} Hz", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")

    # The package's standard figures (error per axis, efforts, sigma, push) next to it.
    for path in run_figures(logs, args.out.parent, scenario.description):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
