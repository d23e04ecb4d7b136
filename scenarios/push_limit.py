"""The largest shove a controller recovers from while walking (``l1wbc push-limit``).

A shove is the scenario's ``disturbance.pulse_*`` push (its time, duration and direction as
the file gives them); :func:`push_limit` searches its force. A trial **recovers** when the
run ends without a fall or divergence (status ``ok``), no foot slipped more than
:data:`SLIP_LIMIT_M`, and the trunk is back on its commanded path: at the run's end within
:data:`RECOVERY_PATH_ERROR_M` of the path's point of that instant (``final_path_error_mm``
of :mod:`scenarios.metrics`).

The search assumes that a harder shove is no easier to recover from. It first checks that
``high`` fails (else ``high`` is reported, with no failure found) and that the scenario
without the shove recovers (else nothing does), then bisects between the largest recovered
and the smallest failed force until they are ``resolution`` apart. The result keeps every
trial, so the reported largest recovered shove has a recovered trial at it and a failed
one within ``resolution`` above it.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from scenarios.config import Scenario
from scenarios.schema import ScenarioError

RECOVERY_PATH_ERROR_M = 0.05
"""Back on the path: the trunk within this of the path's point at the run's end [m]."""
SLIP_LIMIT_M = 0.02
"""A foot slipping more than this [m] has lost its footing: not recovered."""


@dataclass(frozen=True)
class PushTrial:
    """One run with a shove of ``force`` [N].

    Attributes:
        force: the shove's force [N] (``disturbance.pulse_amplitude``).
        recovered: see the module docstring.
        reason: why it did not recover ("" when it did).
        max_path_error_mm: the trunk's largest distance to its path [mm].
        final_path_error_mm: the distance at the run's end [mm].
    """

    force: float
    recovered: bool
    reason: str
    max_path_error_mm: float
    final_path_error_mm: float


@dataclass(frozen=True)
class PushLimit:
    """The search's result for one controller.

    Attributes:
        controller: the controller spec.
        largest_recovered: the largest force a trial recovered from [N] (None: not even
            the scenario without the shove).
        smallest_failed: the smallest force a trial failed at [N] (None: ``high``
            recovered).
        trials: every trial, in the order run.
    """

    controller: str
    largest_recovered: float | None
    smallest_failed: float | None
    trials: tuple[PushTrial, ...]


def check_shove(s: Scenario) -> None:
    """Refuse a scenario without a shove to search (ScenarioError naming the key)."""
    d = s.disturbance
    if d.pulse_duration <= 0.0:
        raise ScenarioError("disturbance.pulse_duration", d.pulse_duration,
                            "must be > 0: the search varies the force of this shove")
    if d.pulse_time + d.pulse_duration >= s.duration:
        raise ScenarioError("disturbance.pulse_time", d.pulse_time,
                            f"the shove must end before the run does ({s.duration:g} s), "
                            "so that the run shows whether the robot recovers")
    if not s.gait.walking:
        raise ScenarioError("gait.kind", s.gait.kind, "the search is for a walking robot "
                            "(a trot or a crawl) that must get back on its path")


def trial(s: Scenario, controller: str, force: float) -> PushTrial:
    """Run ``s`` with a shove of ``force`` [N] and judge it (module docstring)."""
    from scenarios.metrics import compute_metrics  # the simulation stack, on use
    from scenarios.runner import simulate

    shoved = replace(s, disturbance=replace(s.disturbance, pulse_amplitude=float(force)))
    log = simulate(shoved, controller)
    m = compute_metrics(log)
    final, worst = m.get("final_path_error_mm", float("nan")), m.get("max_path_error_mm",
                                                                      float("nan"))
    if log.status != "ok":
        reason = log.message or log.status
    elif m.get("max_slip_mm", 0.0) > 1e3 * SLIP_LIMIT_M:
        reason = f"a foot slipped {m['max_slip_mm']:.0f} mm"
    elif not final <= 1e3 * RECOVERY_PATH_ERROR_M:
        reason = f"{final:.0f} mm off its path at the end"
    else:
        reason = ""
    return PushTrial(float(force), not reason, reason, worst, final)


def push_limit(s: Scenario, controller: str, high: float, resolution: float,
               run: Callable[[Scenario, str, float], PushTrial] = trial,
               report: Callable[[PushTrial], None] | None = None) -> PushLimit:
    """The largest shove ``controller`` recovers from in ``s``, to within ``resolution``
    [N], searched in [0, ``high``] [N] (module docstring). ``run`` runs one trial;
    ``report`` is told each trial as it ends."""
    if not (high > 0.0 and 0.0 < resolution <= high):
        raise ValueError(f"need 0 < resolution <= high, got {resolution} and {high}")
    trials: list[PushTrial] = []

    def attempt(force: float) -> bool:
        outcome = run(s, controller, force)
        trials.append(outcome)
        if report is not None:
            report(outcome)
        return outcome.recovered

    if attempt(high):
        return PushLimit(controller, high, None, tuple(trials))
    if not attempt(0.0):
        return PushLimit(controller, None, 0.0, tuple(trials))
    low, failed = 0.0, high
    while failed - low > resolution:
        middle = 0.5 * (low + failed)
        if attempt(middle):
            low = middle
        else:
            failed = middle
    return PushLimit(controller, low, failed, tuple(trials))


# --- the command line ----------------------------------------------------------------------


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``l1wbc push-limit SCENARIO``."""
    parser = sub.add_parser("push-limit", help="find the largest shove (disturbance.pulse_*) "
                            "each controller recovers from while walking")
    parser.add_argument("scenario", help="built-in scenario name or path to a TOML file")
    parser.add_argument("--controller", action="append", metavar="NAME",
                        help="controller spec (repeatable; default: the file's list)")
    parser.add_argument("--high", type=_positive, default=600.0, metavar="N",
                        help="the largest force tried [N] (default 600)")
    parser.add_argument("--resolution", type=_positive, default=10.0, metavar="N",
                        help="stop when the recovered and failed forces are this close [N] "
                             "(default 10)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario value by dotted key, value parsed as TOML")
    parser.add_argument("--json", type=Path, metavar="FILE",
                        help="also write the trials and the limits as JSON")
    return parser


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
    return value


def run_cli(args: argparse.Namespace) -> int:
    """``l1wbc push-limit``: search each controller, print the table; 0 on success."""
    from scenarios.build import check_runnable, load_scenario
    from scenarios.output import check_file_destination, write_atomic
    from scenarios.validation import check_controller_spec

    s = load_scenario(args.scenario, args.set)
    check_shove(s)
    controllers = args.controller or s.controllers
    for i, spec in enumerate(controllers):
        check_controller_spec(f"--controller[{i}]", spec)
    check_runnable(s, controllers)
    if args.resolution > args.high:
        raise ScenarioError("--resolution", args.resolution, f"must be at most --high = "
                            f"{args.high:g} N")
    if args.json:
        check_file_destination(args.json, "--json")
    d = s.disturbance
    print(f"{s.name}: a shove along {d.direction} for {d.pulse_duration:g} s from "
          f"{d.pulse_time:g} s; recovered = no fall, no {1e3 * SLIP_LIMIT_M:.0f} mm slip, "
          f"within {1e3 * RECOVERY_PATH_ERROR_M:.0f} mm of the path at {s.duration:g} s",
          flush=True)
    limits = []
    for controller in controllers:
        def say(outcome: PushTrial, controller: str = controller) -> None:
            verdict = "recovered" if outcome.recovered else f"failed ({outcome.reason})"
            print(f"  {controller}: {outcome.force:7.1f} N  {verdict}", flush=True)

        limits.append(push_limit(s, controller, args.high, args.resolution, report=say))
    print(limits_table(s, limits))
    if args.json:
        write_atomic(args.json, json.dumps({
            "scenario": s.name, "pulse_time_s": d.pulse_time,
            "pulse_duration_s": d.pulse_duration, "direction": list(d.direction),
            "high_n": args.high, "resolution_n": args.resolution,
            "limits": [asdict(limit) for limit in limits]}, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def limits_table(s: Scenario, limits: list[PushLimit]) -> str:
    """One row per controller: the largest recovered and smallest failed shove, with the
    impulse of the largest [N s]."""
    duration = s.disturbance.pulse_duration
    rows = [("scenario", "controller", "largest recovered [N]", "impulse [N s]",
             "smallest failed [N]", "trials")]
    for limit in limits:
        largest = limit.largest_recovered
        rows.append((s.name, limit.controller, "-" if largest is None else f"{largest:.1f}",
                     "-" if largest is None else f"{largest * duration:.1f}",
                     "-" if limit.smallest_failed is None else f"{limit.smallest_failed:.1f}",
                     str(len(limit.trials))))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
             for row in rows]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)
