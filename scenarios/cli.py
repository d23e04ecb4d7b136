"""The ``l1wbc`` command line (also ``python -m scenarios``).

Exit codes: 0 success; 1 a run diverged, fell, or stopped because its controller or a
plug-in allocator raised (its partial results are still written) or, for ``sweep``, some
cases ended in error or timeout; 2 bad input (one message naming the key and the value,
no traceback, nothing run); 3 the run succeeded and was written, but the visualization
failed; 4 an internal error (a bug: one line, the traceback with ``L1WBC_DEBUG=1``);
5 no space to write the results (a full disk or quota, or ``ulimit -f``: one line, nothing
half-written kept, no temporary file left); 130 interrupted; 141 the reader of stdout
closed the pipe (``l1wbc list | head -1``: the rest of the output is discarded quietly).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import traceback
from pathlib import Path

from robots.errors import ConfigError
from scenarios import build, plot_dir, push_limit
from scenarios.build import load_scenario
from scenarios.files import builtin_names, read_raw
from scenarios.output import (
    NO_SPACE,
    OutputFolder,
    check_file_destination,
    check_folder_destination,
    safe_stem,
)
from scenarios.sweep import cli as sweep_cli
from scenarios.validation import check_controller_spec

PAPER_SCENARIOS = ("paper-fig3", "paper-fig4", "paper-fig5", "paper-fig6", "paper-fig7")
ROBOT_SCENARIOS = ("z1-rail-reach", "z1-rail-mass", "z1-rail-push", "panda-reach",
                   "anymal-kinova-reach", "b1z1-reach", "b1z1-mass", "b1z1-sway", "b1z1-push",
                   "b1z1-walk-world", "b1z1-walk", "b1z1-walk-carry", "b1z1-walk-heavy",
                   "b1z1-walk-fast", "b1z1-turn", "b1z1-walk-push", "b1z1-gait-switch",
                   "b1z1-slope", "b1z1-rough", "b1z1-steps", "go2-stand-load", "go2-trot")
CROSSCHECK_SCENARIOS = ("b1z1-reach", "b1z1-mass", "b1z1-walk", "b1z1-walk-carry",
                        "b1z1-walk-heavy", "b1z1-walk-fast", "b1z1-turn", "b1z1-walk-push",
                        "b1z1-gait-switch", "b1z1-slope", "b1z1-rough", "b1z1-steps")
"""Rerun on the other contact plant (MuJoCo) by ``l1wbc robots``."""
EXIT_OK, EXIT_DIVERGED, EXIT_BAD_INPUT, EXIT_VIEWER, EXIT_INTERNAL = 0, 1, 2, 3, 4
"""Exit codes: ok; a run diverged, fell or raised in a plug-in (results written); bad
input (nothing run); the viewer failed (results written); an internal error (a bug).
130: interrupted; 141: stdout's reader closed the pipe."""
EXIT_NO_SPACE = 5
"""A write failed for want of space (ENOSPC, EDQUOT, EFBIG): nothing half-written kept."""
EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE
"""The reader of stdout closed it early (``l1wbc list | head -1``): 141, as a shell reports
a tool that SIGPIPE ended."""
BAD_INPUT = (ConfigError,)
"""Every configuration error (scenario keys, L1 design, allocators) derives from this."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="l1wbc", description="L1-adaptive Cartesian control: run the paper's scenarios.")
    parser.add_argument("--version", action=_VersionAction,
                        help="print the version and the whole-body tick's path, and exit")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run one scenario for one or more controllers")
    run.add_argument("scenario", help="built-in scenario name or path to a TOML file")
    run.add_argument("--controller", action="append", metavar="NAME",
                     help="pd, l1, l1pd or l1pd_ff, optionally NAME@ALLOCATOR (repeatable; "
                          "default: the file's list)")
    run.add_argument("--out", type=Path, help="output folder (default: results/<name>)")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scenario value by dotted key, value parsed as TOML")
    run.add_argument("--html", type=Path, metavar="FILE",
                     help="also write a self-contained HTML replay (meshcat animation)")
    run.add_argument("--viz", action="store_true",
                     help="replay the rollouts in a live meshcat viewer (127.0.0.1)")
    run.add_argument("--viz-host", default="127.0.0.1", metavar="HOST",
                     help="address the viewer's web port binds to (give 0.0.0.0 explicitly "
                          "to expose it)")
    run.add_argument("--viz-port", type=_port, default=7000, metavar="PORT",
                     help="web port of the viewer (1024-65535; default 7000)")
    run.add_argument("--realtime", action="store_true",
                     help="with --viz: play at wall-clock speed (default: as fast as the "
                          "viewer takes 30 frames per simulated second)")
    run.add_argument("--viz-once", action="store_true",
                     help="with --viz: replay once and exit (default: replay in a loop "
                          "until Ctrl-C, or Enter on a terminal, so a late browser sees it)")
    run.add_argument("--allow-unstable", action="store_true",
                     help="run a controller whose closed loop the check finds unstable "
                          "about its hold (refused by default: URDF robots, standing legged "
                          "ones included)")

    paper = sub.add_parser("paper", help="run the paper's five figure scenarios")
    paper.add_argument("--out", type=Path, default=Path("results/paper"))
    paper.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a value in every paper scenario (e.g. "
                            "controller.allocator=qp_force)")
    paper.add_argument("--html", type=Path, metavar="DIR",
                       help="also write one HTML replay per scenario into DIR")

    robots = sub.add_parser("robots", help="run the real-robot scenarios (Z1 rail, B1 + Z1) "
                            "and the contact-plant cross-check")
    robots.add_argument("--out", type=Path, default=Path("results/robots"))
    robots.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a value in every real-robot scenario")
    robots.add_argument("--only", action="append", metavar="NAME",
                        help="run only these scenarios (repeatable)")
    robots.add_argument("--no-crosscheck", action="store_true",
                        help="skip the MuJoCo rerun of " + ", ".join(CROSSCHECK_SCENARIOS))

    check = sub.add_parser("check", help="print the design checks without simulating")
    check.add_argument("scenario")
    check.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")

    sub.add_parser("list", help="list the built-in scenarios")
    sweep_cli.add_parsers(sub)
    plot_dir.add_parser(sub)
    push_limit.add_parser(sub)
    return parser


def _port(text: str) -> int:
    """A TCP port number a user may bind (argparse reports anything else, exit 2)."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1024 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is outside 1024..65535")
    return port


class _VersionAction(argparse.Action):
    """``--version``: the package's version and which path ``qp_wbc``'s tick takes
    (compiled or Python, and why), computed only when asked."""

    def __init__(self, option_strings, dest, **kwargs) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from importlib.metadata import PackageNotFoundError, version

        from wbc.wholebody.native import active_path

        try:
            number = version("l1wbc")
        except PackageNotFoundError:  # run from a source tree that was never installed
            number = "(not installed)"
        print(f"l1wbc {number}\nwhole-body tick: {active_path()}")
        parser.exit()


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code.

    A reader that stops early (``l1wbc list | head -1``) closes the pipe: the command then
    ends quietly with :data:`EXIT_BROKEN_PIPE`, as a Unix tool killed by SIGPIPE does; the
    rest of its output goes to /dev/null (the pattern of the CPython docs' note on
    SIGPIPE), so nothing is reported at exit."""
    try:
        code = _main(argv)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return code
    except BrokenPipeError:
        if not _stdout_gone():
            return _internal_error(BrokenPipeError("a pipe other than stdout was closed"))
        _discard_stdout()
        return EXIT_BROKEN_PIPE


def _stdout_gone() -> bool:
    """True when stdout is a pipe whose reader has closed it (or cannot be polled)."""
    import select

    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & (select.POLLERR | select.POLLHUP) for _, events in poll.poll(0))
    except (OSError, ValueError, AttributeError):
        return True


def _discard_stdout() -> None:
    """Point stdout's file descriptor at /dev/null (what is still buffered goes there)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def _internal_error(exc: BaseException) -> int:
    """Report a bug in one line (the traceback with ``L1WBC_DEBUG=1``)."""
    if os.environ.get("L1WBC_DEBUG"):
        traceback.print_exception(exc)
    print(f"l1wbc: internal error: {type(exc).__name__}: {exc} (this is a bug in l1wbc; "
          "rerun with L1WBC_DEBUG=1 for the traceback and report it)", file=sys.stderr)
    return EXIT_INTERNAL


def _main(argv: list[str] | None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "list":
            return _list()
        if args.command == "check":
            scenario = load_scenario(args.scenario, args.set)
            build.check_runnable(scenario, scenario.controllers)  # allocators and solvers too
            from scenarios.checks import design_report_text  # the design stack, on demand

            print(design_report_text(scenario))
            return 0
        if args.command == "run":
            return _run(args)
        if args.command in ("sweep", "sweep-plot"):
            return sweep_cli.run(args)
        if args.command == "robots":
            return _robots(args)
        if args.command == "plot":
            return plot_dir.run(args)
        if args.command == "push-limit":
            return push_limit.run_cli(args)
        return _paper(args)
    except BAD_INPUT as exc:
        print(f"l1wbc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("l1wbc: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        raise  # the reader of stdout has gone: main ends quietly
    except OSError as exc:
        if exc.errno not in NO_SPACE:
            return _internal_error(exc)
        where = f" writing {exc.filename}" if exc.filename else ""
        print(f"l1wbc: error: cannot write the results: {exc.strerror or exc}{where} (a "
              "full disk or quota, or the file-size limit of ulimit -f); nothing "
              "half-written is kept: make room and run again", file=sys.stderr)
        return EXIT_NO_SPACE
    except Exception as exc:  # noqa: BLE001 - a bug: one line, its own exit code
        return _internal_error(exc)


def _list() -> int:
    for name in builtin_names():
        raw, _ = read_raw(name)
        print(f"{name:16s} {raw.get('description', '')}")
    return 0


def _refuse_unstable(scenario, controllers: list[str], key: str) -> None:
    """Refuse, before anything runs, a controller whose closed loop about the hold the
    numerical check finds unstable (robots from URDF, fixed-base or standing legged:
    scenarios.sampled_loop; a walking robot has no hold)."""
    if scenario.robot.kind != "urdf" or scenario.gait.walking:
        return
    import numpy as np

    from scenarios import build
    from scenarios.sampled_loop import refusal

    build.check_runnable(scenario, controllers, key=key)  # what cannot run at all, first
    for i, spec in enumerate(controllers):
        try:
            why = refusal(scenario, spec)
        except (np.linalg.LinAlgError, ArithmeticError, ValueError) as exc:
            print(f"l1wbc: warning: {key}[{i}] = {spec!r}: the closed-loop check failed "
                  f"numerically ({type(exc).__name__}: {exc}); running without it",
                  file=sys.stderr)
            continue
        if why:
            raise ConfigError(f"{key}[{i}]", spec, why)


def _run(args: argparse.Namespace) -> int:
    from scenarios import report  # the simulation stack: loaded by the commands that run

    scenario = load_scenario(args.scenario, args.set)
    if args.html:  # a replay that cannot be written is bad input, found before any run
        check_file_destination(args.html, "--html")
    if args.viz:
        _check_viewer_address(args.viz_host, args.viz_port)
    controllers = args.controller or scenario.controllers
    key = "--controller" if args.controller else "controllers"
    for i, spec in enumerate(controllers):
        check_controller_spec(f"--controller[{i}]", spec)
    if not args.allow_unstable:
        _refuse_unstable(scenario, controllers, key)
    out = args.out or Path("results") / scenario.name
    result = report.run_scenario(scenario, controllers, out, key=key, progress=True,
                                 legged_loop=True)
    print(report.metrics_table({scenario.name: result.metrics}))
    for message in result.messages:
        print(f"l1wbc: {message}", file=sys.stderr)
    for warning in result.warnings:
        print(f"l1wbc: warning: {warning}", file=sys.stderr)
    print(f"wrote {out}/ (run.json, metrics.json, "
          f"{', '.join(safe_stem(c) + '.npz' for c in controllers)}, {result.figure.name})")
    logs = list(result.logs.values())
    viz_ok = True
    if args.html:
        viz_ok &= _visualize(lambda viz: print(f"wrote {viz.export_html(logs, args.html)}"))
    if args.viz:
        viz_ok &= _visualize(lambda viz: _live(viz, logs, args, out))
    if result.messages:
        return 1
    return 0 if viz_ok else 3


def _check_viewer_address(host: str, port: int) -> None:
    """A viewer address that cannot work is bad input, found before any run: a host that
    is not this machine's, or a web port another program holds (bound once and released;
    the live viewer picks its own free command port)."""
    from robots.viz.errors import BadHostError, PortInUseError, ViewerAddressError, VizError
    from robots.viz.server import check_address

    try:
        check_address(host, port, None, bind=True)
    except BadHostError as exc:
        raise ConfigError("--viz-host", host, str(exc)) from None
    except (PortInUseError, ViewerAddressError) as exc:
        raise ConfigError("--viz-port", port, str(exc)) from None
    except VizError as exc:
        raise ConfigError("--viz-host/--viz-port", f"{host}:{port}", str(exc)) from None


def _visualize(action) -> bool:
    """Run a visualization step; its failure is reported, results are already on disk."""
    try:
        import robots.viz as viz

        action(viz)
        return True
    except Exception as exc:  # noqa: BLE001 - any viewer failure must not lose a run
        if isinstance(exc, OSError) and exc.errno in NO_SPACE:
            raise  # a full disk is its own exit code, as for the results
        print(f"l1wbc: visualization failed ({type(exc).__name__}: {exc}); the results "
              "above are written", file=sys.stderr)
        return False


LOOP_PAUSE_S = 1.0
"""Pause between two loops of the live replay [s]."""


def _live(viz, logs, args: argparse.Namespace, out: Path) -> None:
    """Replay in the live viewer: once (``--viz-once``), or in a loop until the user stops
    it (Ctrl-C anywhere, or Enter on a terminal), so a browser opened late sees the run."""
    with viz.start_server(host=args.viz_host, port=args.viz_port, zmq_port=None,
                          log_path=out / "meshcat-server.log") as server:
        how = "once" if args.viz_once else (
            "in a loop until you press Enter or Ctrl-C" if sys.stdin.isatty()
            else "in a loop until you press Ctrl-C (or send SIGINT)")
        stop = threading.Event()
        _stoppable_by_sigint()  # before the address is printed: a script that reads it and
        try:                    # sends SIGINT at once must stop the viewer
            print(f"meshcat viewer: {server.web_url} (log: {server.log_path}); replaying "
                  f"{how}", flush=True)
            if sys.stdin.isatty() and not args.viz_once:
                threading.Thread(target=lambda: (sys.stdin.readline(), stop.set()),
                                 daemon=True).start()
            while True:
                viz.replay(logs, server, realtime=args.realtime, stop=stop)
                if args.viz_once or stop.wait(LOOP_PAUSE_S):
                    break
        except KeyboardInterrupt:
            print("l1wbc: viewer stopped", file=sys.stderr)


def _stoppable_by_sigint() -> None:
    """Let SIGINT stop the live loop even when this process started with SIGINT ignored or
    blocked (a job started with ``&`` from a script inherits SIG_IGN, and Python then never
    installs its KeyboardInterrupt handler)."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _paper(args: argparse.Namespace) -> int:
    from scenarios import report  # the simulation stack: loaded by the commands that run

    out: Path = args.out
    scenarios = [load_scenario(name, args.set) for name in PAPER_SCENARIOS]  # bad input first
    for scenario in scenarios:
        build.check_runnable(scenario, scenario.controllers)
    if args.html:
        check_folder_destination(args.html, "--html")
    summary, failed = {}, False
    with OutputFolder(out, {"command": "paper", "scenarios": list(PAPER_SCENARIOS)}) as folder:
        for scenario in scenarios:
            name = scenario.name
            print(f"running {name}: {scenario.description}", flush=True)
            result = report.run_scenario(scenario, scenario.controllers, folder / name,
                                         publish=False)
            summary[name] = result.metrics
            if args.html:
                args.html.mkdir(parents=True, exist_ok=True)
                _visualize(lambda viz, r=result, n=name: viz.export_html(
                    list(r.logs.values()), args.html / f"{n}.html"))
            for message in result.messages:
                failed = True
                print(f"l1wbc: {message}", file=sys.stderr)
        noise = report.noise_study(folder / "paper-noise", args.set)
        table = report.metrics_table(summary)
        noise_table = report.noise_table(noise)
        print(table)
        print()
        print(noise_table)
        (folder / "summary.json").write_text(report.to_json({"paper": summary, "noise": noise}))
        (folder / "summary.md").write_text(report.metrics_markdown(summary) + "\n\n"
                                           + report.noise_markdown(noise) + "\n")
    print(f"wrote {out}/ (summary.json, summary.md, one folder per scenario with figure)")
    return 1 if failed else 0


def _robots(args: argparse.Namespace) -> int:
    from scenarios import report  # the simulation stack: loaded by the commands that run

    out: Path = args.out
    names = args.only or list(ROBOT_SCENARIOS)
    for name in names:
        if name not in ROBOT_SCENARIOS:
            raise ConfigError("--only", name, f"must be one of {ROBOT_SCENARIOS}")
    scenarios = {name: load_scenario(name, args.set) for name in names}  # bad input first
    for scenario in scenarios.values():
        build.check_runnable(scenario, scenario.controllers)
    summary, crosscheck, failed = {}, {}, False
    with OutputFolder(out, {"command": "robots", "scenarios": names}) as folder:
        for name, scenario in scenarios.items():
            print(f"running {name}: {scenario.description}", flush=True)
            result = report.run_scenario(scenario, scenario.controllers, folder / name,
                                         publish=False)
            summary[name] = result.metrics
            for message in result.messages:
                failed = True
                print(f"l1wbc: {message}", file=sys.stderr)
            if name in CROSSCHECK_SCENARIOS and not args.no_crosscheck:
                other = load_scenario(name, [*args.set, "plant.contact_model=mujoco"])
                print(f"running {name} on the MuJoCo contact plant", flush=True)
                checked = report.run_scenario(other, other.controllers,
                                              folder / f"{name}-mujoco", publish=False)
                crosscheck[name] = {"pinocchio": result.metrics, "mujoco": checked.metrics}
        print(report.metrics_table(summary))
        if crosscheck:
            print()
            print(report.crosscheck_table(crosscheck))
        (folder / "summary.json").write_text(report.to_json({"robots": summary,
                                                              "crosscheck": crosscheck}))
        (folder / "summary.md").write_text(report.metrics_markdown(summary) + "\n\n"
                                           + report.crosscheck_markdown(crosscheck) + "\n")
    print(f"wrote {out}/ (summary.json, summary.md, one folder per scenario with figure)")
    return 1 if failed else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
