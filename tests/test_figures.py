"""Per-run figures (scenarios.figures, ``l1wbc plot RUN_DIR``): the named panels, limit
lines, saturation shading, QP diagnostics from memory and from files, contacts, legends
outside the data, and a module import that does not pull in matplotlib."""

from __future__ import annotations

import argparse
import functools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenarios import figures, plot_dir
from scenarios.build import load_scenario
from scenarios.log import RunLog
from scenarios.plots import qp_arrays, qp_series
from scenarios.runner import simulate
from scenarios.schema import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
PAPER = ("pd", "l1pd@qp_force")


@functools.cache
def paper_logs() -> tuple[RunLog, ...]:
    """paper-limits, 2 s: the 0.25 s lift at t = 1 s drives both efforts to their limits."""
    s = load_scenario("paper-limits", ["duration=2.0"])
    return tuple(simulate(s, c) for c in PAPER)


@functools.cache
def b1z1_log() -> RunLog:
    """b1z1-reach, 0.3 s: four stance feet, 18 actuators, the whole-body QP."""
    return simulate(load_scenario("b1z1-reach", ["duration=0.3"]), "l1pd")


@functools.cache
def paper_figures() -> dict:
    return figures.build_figures(list(paper_logs()), "paper-limits: test")


def _titles(fig) -> list[str]:
    return [ax.get_title() for ax in fig.axes]


def _gid(ax, gid: str) -> list:
    return [a for a in ax.get_children() if a.get_gid() == gid]


def test_importing_figures_does_not_import_matplotlib():
    code = ("import scenarios.figures, scenarios.plots, sys; "
            "assert 'matplotlib.pyplot' not in sys.modules; "
            "assert 'matplotlib' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)


def test_paper_limits_has_the_figures_with_data():
    assert set(paper_figures()) == {"error", "efforts", "sigma", "qp"}  # no push, contacts


def test_error_panels_are_named_by_the_logs_axes():
    fig = paper_figures()["error"]
    assert paper_logs()[0].axes == ["x", "z"]
    assert [t.split(":")[0] for t in _titles(fig)] == ["x", "z"]
    assert all("[mm]" in ax.get_ylabel() for ax in fig.axes)
    for ax in fig.axes:  # one line per controller, labelled with its allocator
        assert [line.get_label() for line in ax.lines] == ["pd @ jt", "l1pd @ qp_force"]


def test_efforts_show_the_limits_dashed_and_the_saturation():
    fig = paper_figures()["efforts"]
    axes = np.array(fig.axes).reshape(2, 2)  # rows F_b, tau; columns pd, l1pd@qp_force
    for row, (symbol, limit, unit) in enumerate([("F_b", 30.0, "[N]"), ("tau", 32.0, "[N m]")]):
        assert symbol in axes[row, 0].get_title() and unit in axes[row, 0].get_ylabel()
        for ax in axes[row]:
            limits = sorted(line.get_ydata()[0] for line in _gid(ax, "limit"))
            assert limits == [-limit, limit]
            assert all(line.get_linestyle() == "--" for line in _gid(ax, "limit"))
            assert _gid(ax, "saturation"), ax.get_title()  # both controllers saturate
            assert "saturated" in ax.get_title()
    assert "pd @ jt" in axes[0, 0].get_title()
    assert "l1pd @ qp_force" in axes[0, 1].get_title()


def test_sigma_only_for_l1_with_labelled_columns():
    fig = paper_figures()["sigma"]
    titles = _titles(fig)
    assert titles == ["$\\sigma_{1,x}$ (matched)", "$\\sigma_{2,x}$ (unmatched)",
                      "$\\sigma_{1,z}$ (matched)", "$\\sigma_{2,z}$ (unmatched)"]
    labels = {line.get_label() for ax in fig.axes for line in ax.lines}
    assert labels == {"l1pd @ qp_force"}  # pd has no sigma
    assert "[N]" in fig.axes[0].get_ylabel() and "[m/s]" in fig.axes[1].get_ylabel()


def test_qp_diagnostics_from_memory_name_the_allocator():
    fig = paper_figures()["qp"]
    solve, iterations = fig.axes
    assert solve.get_yscale() == "log" and "[us]" in solve.get_ylabel()
    labels = [line.get_label() for line in solve.lines if not line.get_label().startswith("_")]
    assert [label.split(":")[0] for label in labels] == ["l1pd @ qp_force"]
    assert len(iterations.lines[0].get_ydata()) == len(paper_logs()[1].t)


def test_qp_fallback_ticks_are_shaded():
    log = paper_logs()[1]
    info = [dict(i, fallback=1.0 <= t < 1.1) for i, t in zip(log.qp_info, log.t, strict=True)]
    failing = RunLog(log.controller, log.scenario, log.arrays, qp_info=info, meta=log.meta)
    fig = figures.qp_figure([failing], ["l1pd @ qp_force"], "fallback")
    for ax in fig.axes:
        assert _gid(ax, "fallback")
    assert "100 fallback ticks" in fig.axes[1].lines[0].get_label()


def test_every_title_names_the_allocators():
    for kind, fig in paper_figures().items():
        title = fig.get_suptitle()
        assert "allocator:" in title, kind
        assert "qp_force" in title, kind
        if kind in ("error", "efforts"):
            assert "jt" in title, kind


def test_legends_lie_outside_the_axes():
    for kind, fig in {**paper_figures(), **figures.build_figures([b1z1_log()], "b")}.items():
        fig.canvas.draw()
        for ax in fig.axes:
            legend = ax.get_legend()
            if legend is not None:
                box, frame = legend.get_window_extent(), ax.get_window_extent()
                assert box.x0 >= frame.x1, (kind, ax.get_title())


def test_run_figures_writes_the_pngs(tmp_path):
    paths = figures.run_figures(list(paper_logs()), tmp_path, "paper-limits: test")
    assert [p.name for p in paths] == [f"paper-limits-{k}.png"
                                       for k in ("error", "efforts", "sigma", "qp")]
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_b1z1_groups_and_contacts():
    log = b1z1_log()
    assert len(log.meta["actuators"]) == 18
    found = figures.build_figures([log], "b1z1-reach: test")
    assert set(found) == {"error", "efforts", "sigma", "qp", "contacts"}
    assert [t.split(":")[0] for t in _titles(found["error"])] == ["x", "y", "z"]
    efforts = found["efforts"]
    assert [t.split(":")[0] for t in _titles(efforts)] == ["legs", "arm"]
    legs, arm = efforts.axes
    assert len(legs.lines) == 12 + 1 and len(arm.lines) == 6 + 1  # joints + the 100 % line
    assert "[%]" in legs.get_ylabel()
    normal, slip = found["contacts"].axes
    feet = [line for line in normal.lines if line.get_gid() != "min_normal"]
    assert [line.get_label() for line in feet] == log.meta["contacts"]
    assert len(feet) == 4
    (minimum,) = _gid(normal, "min_normal")
    assert minimum.get_ydata()[0] == pytest.approx(10.0)
    assert len(slip.lines) == 4 and "[mm]" in slip.get_ylabel()
    assert "qp_wbc" in found["contacts"].get_suptitle()


def test_push_figure_only_when_a_push_acts():
    log = b1z1_log()
    assert figures.push_figure([log], ["l1pd"], "no push") is None
    pushed = RunLog(log.controller, log.scenario, {**log.arrays, "push": np.zeros_like(
        log.push)}, meta=log.meta)
    pushed.arrays["push"][:, 1] = 40.0 * np.sin(2 * np.pi * log.t)
    fig = figures.push_figure([pushed], ["l1pd @ qp_wbc"], "push")
    assert [line.get_label() for line in fig.axes[0].lines] == ["push y"]
    assert "[N]" in fig.axes[0].get_ylabel()


def test_qp_arrays_round_trip_through_the_npz(tmp_path):
    log = paper_logs()[1]
    saved = RunLog(log.controller, log.scenario, {**log.arrays, **qp_arrays(log.qp_info)},
                   meta=log.meta)
    saved.save(tmp_path / "l1pd@qp_force.npz")
    loaded = RunLog.load(tmp_path / "l1pd@qp_force.npz")
    assert not loaded.qp_info
    from_file, in_memory = qp_series(loaded), qp_series(log)
    for name in from_file:
        np.testing.assert_array_equal(from_file[name], in_memory[name])
    assert from_file["qp_fallback"].dtype == bool


def test_plot_run_dir_and_the_cli(tmp_path, capsys):
    log = paper_logs()[1]
    RunLog(log.controller, log.scenario, {**log.arrays, **qp_arrays(log.qp_info)},
           meta=log.meta).save(tmp_path / "l1pd@qp_force.npz")
    RunLog(log.controller, log.scenario, log.arrays, meta=log.meta).save(
        tmp_path / "other.npz")  # same controller twice: file stems tell them apart
    parser = argparse.ArgumentParser()
    plot_dir.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["plot", str(tmp_path), "--out", str(tmp_path / "png")])
    assert plot_dir.run(args) == 0
    written = sorted(p.name for p in (tmp_path / "png").iterdir())
    assert written == sorted(["paper-limits.png", *(f"paper-limits-{k}.png"  # as `run` draws
                                                   for k in ("error", "efforts", "sigma",
                                                             "qp"))])
    assert capsys.readouterr().out.count("wrote ") == 5


def test_plot_run_dir_errors(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist") as err:
        plot_dir.plot_run_dir(tmp_path / "missing")
    assert err.value.key == "RUN_DIR"
    with pytest.raises(ScenarioError, match="no <controller>.npz"):
        plot_dir.plot_run_dir(tmp_path)
    (tmp_path / "pd.npz").write_bytes(b"not an npz")
    with pytest.raises(ScenarioError, match="pd.npz is not a run log"):
        plot_dir.plot_run_dir(tmp_path)


def test_plot_refuses_a_folder_that_mixes_robots(tmp_path):
    log = paper_logs()[0]
    log.save(tmp_path / "pd.npz")
    other = {**log.scenario, "robot": {**log.scenario.get("robot", {}), "kind": "urdf",
                                       "preset": "z1-rail"}}
    RunLog(log.controller, other, log.arrays, meta=log.meta).save(tmp_path / "l1pd.npz")
    with pytest.raises(ScenarioError, match="holds runs of different robots"):
        plot_dir.plot_run_dir(tmp_path, tmp_path / "png")
    assert not (tmp_path / "png").exists()
