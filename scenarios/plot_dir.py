"""``l1wbc plot RUN_DIR``: the per-run figures of a folder that ``l1wbc run`` wrote.

Everything read from the folder's files is checked before it is used: a run log's arrays
must have the shapes :mod:`scenarios.log` documents (one row per tick, the widths its
task axes, actuators and contacts give), the fields the figures read must have their
types, and the scenario name that names the PNGs must be a plain file name
(:func:`scenarios.validation.check_name`): a log naming ``../../x`` or ``/tmp/x`` is
refused (exit 2) and nothing is written. The PNGs are drawn into a staging folder and
renamed into place: a full disk leaves no half-written figure.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
from pathlib import Path

from scenarios.figures import run_figures
from scenarios.log import ARRAYS, CONTACT_ARRAYS, RunLog
from scenarios.output import check_folder_destination
from scenarios.plots import controller_label, tracking_figure
from scenarios.schema import ScenarioError
from scenarios.validation import check_name

QP_ARRAYS = ("qp_solve_us", "qp_iterations", "qp_fallback")
"""Per-tick allocator diagnostics: (N,) each, or shorter (a run stopped in a tick)."""
WIDTHS = {"push": 3, "ee": 3, "trunk": 6}
"""Arrays of a fixed width (their second dimension)."""
NDIM = {"t": 1, "contact_force": 3, **dict.fromkeys(QP_ARRAYS, 1)}
"""Dimensions of the arrays that are not (N, width) matrices."""


def load_run_dir(run_dir: Path) -> tuple[list[RunLog], list[str]]:
    """The logs of every ``<controller>.npz`` in ``run_dir`` (in the scenario's controller
    order) and their file stems; :class:`ScenarioError` on ``RUN_DIR`` if there are none,
    or one cannot be read or is not a run log (:func:`log_problem`)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        reason = "is not a folder" if run_dir.exists() else "does not exist"
        raise ScenarioError("RUN_DIR", str(run_dir), f"{reason}; give a folder written by "
                            "`l1wbc run` (e.g. results/paper-fig5)")
    files = sorted(run_dir.glob("*.npz"))
    if not files:
        inner = sorted({p.parent.name for p in run_dir.glob("*/*.npz")})
        hint = f"; its subfolders {', '.join(inner[:4])} have runs" if inner else ""
        raise ScenarioError("RUN_DIR", str(run_dir), "holds no <controller>.npz run "
                            f"logs{hint}")
    logs = []
    for file in files:
        try:
            log = RunLog.load(file)
            problem = log_problem(log)
        except Exception as exc:  # noqa: BLE001 - any unreadable file gets the one message
            problem = f"{type(exc).__name__}: {exc}"
        if problem:
            raise ScenarioError("RUN_DIR", str(run_dir), f"{file.name} is not a run log "
                                f"written by `l1wbc run` ({problem})")
        check_name("scenario.name", log.scenario.get("name", "run"),
                   f"(in {file.name}) names the figures, so it ")
        logs.append(log)
    order = _controllers_run(run_dir) or [str(c) for c in logs[0].scenario.get(
        "controllers") or [] if isinstance(c, str)]
    ranked = sorted(zip(logs, [f.stem for f in files], strict=True), key=lambda p: (
        order.index(p[0].controller) if p[0].controller in order else len(order), p[1]))
    return [p[0] for p in ranked], [p[1] for p in ranked]


def _is(value: object, kind: type | tuple[type, ...], items: type | tuple | None = None
        ) -> bool:
    """``value`` is a ``kind`` (and, for a list, each entry an ``items``, if given)."""
    return isinstance(value, kind) and (items is None or all(
        isinstance(x, items) and not isinstance(x, bool) for x in value))


def log_problem(log: RunLog) -> str:
    """What makes ``log`` unusable for the figures (``""`` if nothing): missing or
    non-numeric arrays, arrays whose rows or widths disagree with the time axis, the task
    axes, the actuators or the contacts, or metadata fields of the wrong type."""
    if not (_is(log.controller, str) and _is(log.scenario, dict) and _is(log.status, str)
            and _is(log.message, str) and _is(log.meta, dict)):
        return "its metadata is not a controller, scenario, status, message and meta"
    a = log.arrays
    missing = [name for name in ARRAYS if name not in a]
    if missing:
        return f"it has no {missing[0]!r} array"
    n = len(a["t"]) if a["t"].ndim == 1 else -1
    for name, array in a.items():
        if array.dtype.kind not in "biuf":
            return f"its array {name!r} holds {array.dtype}, not numbers"
        ndim = NDIM.get(name, 2)
        if array.ndim != ndim or (array.shape[0] > n if name in QP_ARRAYS
                                  else array.shape[0] != n):
            return (f"its array {name!r} has shape {array.shape}; expected {ndim} "
                    f"dimension(s) and one row per tick of t {a['t'].shape}")
        if name in WIDTHS and array.shape[1] != WIDTHS[name]:
            return f"its array {name!r} has {array.shape[1]} columns, not {WIDTHS[name]}"
    k = a["r"].shape[1]
    for name, width in (("X", 2 * k), ("X_measured", 2 * k), ("r_pd", 2 * k), ("u", k),
                        ("u_applied", k)):
        if a[name].shape[1] != width:
            return (f"its array {name!r} has {a[name].shape[1]} columns; {k} task axes "
                    f"(r) need {width}")
    if a["sigma"].shape[1] not in (0, 2 * k):
        return f"its array 'sigma' has {a['sigma'].shape[1]} columns, not 0 or {2 * k}"
    return _meta_problem(log, k) or _contacts_problem(log)


def _meta_problem(log: RunLog, k: int) -> str:
    """The metadata fields the figures read, checked for their types and sizes."""
    meta, s = log.meta, log.scenario
    axes = meta.get("axes")
    if axes is not None and not (_is(axes, list, str) and len(axes) == k and len(
            set(axes)) == k and set(axes) <= set("xyz")):
        return f"its task axes {axes!r} are not {k} distinct names among x, y, z"
    if axes is None and k > 3:
        return f"it has {k} task axes (r); a robot has at most 3"
    for key in ("actuators", "contacts"):
        if meta.get(key) is not None and not _is(meta[key], list, str):
            return f"its meta {key!r} is not a list of names"
    for key in ("plant", "controller", "command", "gait"):
        if s.get(key) is not None and not isinstance(s[key], dict):
            return f"its scenario {key!r} is not a table"
    limits = [meta.get("effort_limit"), (s.get("plant") or {}).get("effort_limit")]
    if any(x is not None and not _is(x, list, (int, float, type(None))) for x in limits):
        return "its effort limits are not a list of numbers"
    command = s.get("command") or {}
    wbc = (s.get("controller") or {}).get("wbc") or {}
    numbers = [command.get("t_start"), command.get("t_end"), wbc.get("min_normal_force")]
    if not _is(wbc, dict) or any(x is not None and not _is([x], list, (int, float))
                                 for x in numbers):
        return "its scenario's command times or QP force bounds are not numbers"
    texts = [(s.get("controller") or {}).get("allocator"), (s.get("gait") or {}).get("kind"),
             s.get("description")]
    if any(x is not None and not isinstance(x, str) for x in texts):
        return "its scenario's allocator, gait kind or description is not a string"
    return ""


def _contacts_problem(log: RunLog) -> str:
    """The contact arrays: all or none, one column per contact, forces in 3-D."""
    present = [name for name in CONTACT_ARRAYS if name in log.arrays]
    if not present:
        return ""
    if len(present) != len(CONTACT_ARRAYS):
        missing = sorted(set(CONTACT_ARRAYS) - set(present))
        return f"it has contact arrays but not {', '.join(missing)}"
    a = log.arrays
    nc = a["in_contact"].shape[1]
    if a["contact_force"].shape[1:] != (nc, 3) or a["slip"].shape[1] != nc:
        return (f"its contact arrays disagree on the contacts: contact_force "
                f"{a['contact_force'].shape}, in_contact {a['in_contact'].shape}, slip "
                f"{a['slip'].shape}")
    return ""


def _controllers_run(run_dir: Path) -> list[str]:
    """The controllers ``scenario.json`` lists (the ones ``l1wbc run`` ran), else []."""
    try:
        return [str(c) for c in json.loads((run_dir / "scenario.json").read_text())
                .get("controllers", [])]
    except (OSError, ValueError, AttributeError, TypeError):
        return []


def plot_run_dir(run_dir: Path, out_dir: Path | None = None) -> list[Path]:
    """Load every ``<controller>.npz`` in ``run_dir`` and write the figures of
    :func:`scenarios.figures.run_figures` into ``out_dir`` (default: ``run_dir``);
    returns their paths.

    A destination that cannot take the figures (a file, a read-only place) is a
    :class:`ScenarioError` on ``--out`` (or ``RUN_DIR``) before anything is drawn."""

    logs, stems = load_run_dir(run_dir)
    if out_dir is not None:
        check_folder_destination(Path(out_dir), "--out")
    else:
        check_folder_destination(Path(run_dir), "RUN_DIR")
    robots = {json.dumps(log.scenario.get("robot"), sort_keys=True) for log in logs}
    if len(robots) > 1 or len({tuple(log.axes) for log in logs}) > 1:
        raise ScenarioError("RUN_DIR", str(run_dir), "holds runs of different robots or task "
                            f"axes ({', '.join(f'{st}.npz' for st in stems)}): plot one "
                            "scenario's runs at a time")
    labels = [controller_label(log) for log in logs]
    panels = None  # the tracking figure's own titles, unless two runs would share one
    if len(set(labels)) < len(labels):  # e.g. the noise study: one controller, two filters
        labels = panels = [f"{label} [{stem}]"
                           for label, stem in zip(labels, stems, strict=True)]
    s = logs[0].scenario
    name = check_name("scenario.name", s.get("name") or "run")
    title = f"{name}: {s.get('description', '')}"
    out = Path(out_dir or run_dir)
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".l1wbc-plot-", dir=out))
    try:  # drawn into a staging folder, then renamed: no PNG is ever half-written
        drawn = [tracking_figure(logs, title, staging / f"{name}.png", panels),
                 *run_figures(logs, staging, title, labels)]  # the tracking one as `run`'s
        for path in drawn:
            os.replace(path, out / path.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [out / path.name for path in drawn]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``l1wbc plot RUN_DIR [--out DIR]``."""
    plot = sub.add_parser("plot", help="write the per-run figures of a folder written by "
                          "`l1wbc run` (tracking error, efforts, sigma, push, QP, contacts)")
    plot.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                      help="folder with the <controller>.npz files of one scenario")
    plot.add_argument("--out", type=Path, metavar="DIR",
                      help="where to write the PNGs (default: RUN_DIR)")
    return plot


def run(args: argparse.Namespace) -> int:
    """``l1wbc plot``: write the figures and print their paths; 0 on success."""
    for path in plot_run_dir(args.run_dir, args.out):
        print(f"wrote {path}")
    return 0

