"""Sweep plots name axes and metrics with units; the viewer's port-in-use message.

Issue 11, points 3 and 7: heatmap / curve axes and colour bars read "true object mass
[kg]" and "RMS tool error [mm]", not ``plant.object_mass`` / ``rms_error_mm``; every
numeric key of the scenario schema has such a label; a taken viewer port is reported
with the flag (``--viz-port``) and API argument (``port=``) to use instead.
"""

from __future__ import annotations

import re
import socket

import matplotlib.pyplot as plt
import pandas as pd
import pytest

from robots.viz.errors import PortInUseError
from robots.viz.server import _raise_start_error
from scenarios.sweep import plot
from scenarios.sweep.plot import (
    AXIS_LABELS,
    axis_label,
    metric_label,
    schema_unit,
    sweep_figure,
)
from scenarios.sweep.worker import flatten_metrics
from tests.schema_helpers import schema_leaves

UNIT = re.compile(r"\S.* \[[^\[\]]+\]$")
"""A label: a name, then its unit in brackets at the end."""


def _numeric_keys() -> list[str]:
    """Every dotted key of the schema whose value is a number (int or float, not bool)."""
    return [key for key, (hint, _) in schema_leaves().items() if hint in (int, float)]


def _manifest(*keys: str) -> dict:
    return {"name": "labels", "controllers": ["pd", "l1pd"],
            "axes": [{"key": k, "kind": "float", "scale": "linear"} for k in keys]}


def _frame() -> pd.DataFrame:
    rows = []
    for i, (mass, push) in enumerate([(2.5, 0.0), (2.5, 30.0), (10.0, 0.0), (10.0, 30.0)]):
        for controller in ("pd", "l1pd"):
            rows.append({"case_id": f"c{i}", "controller": controller,
                         "plant.object_mass": mass, "disturbance.amplitude": push,
                         "rms_error_mm": 1.0 + mass + push / 10, "max_error_mm": 3.0 * mass,
                         "ss_error_mm_x": 0.1 * mass, "status": "ok", "error": "",
                         "wall_time_s": 0.1})
    rows[-1]["status"] = "diverged"
    return pd.DataFrame(rows)


def _texts(fig) -> list[str]:
    labels = []
    for ax in fig.axes:
        labels += [ax.get_xlabel(), ax.get_ylabel()]
    return [t for t in labels if t]


def test_heatmap_axes_and_colour_bar_have_names_and_units(tmp_path):
    fig = sweep_figure(_frame(), _manifest("plant.object_mass", "disturbance.amplitude"))
    try:
        fig.savefig(tmp_path / "heat.png", dpi=90)
        assert (tmp_path / "heat.png").stat().st_size > 5_000
        heatmaps, colour_bar = fig.axes[:2], fig.axes[-1]
        for ax in heatmaps:
            assert ax.get_xlabel() == "true object mass [kg]"
            assert ax.get_ylabel() == "push amplitude [N]"
        assert colour_bar.get_ylabel() == "RMS tool error [mm]"
        assert "RMS tool error [mm]" in fig.get_suptitle()
        shown = " ".join([*_texts(fig), fig.get_suptitle()])
        assert "plant.object_mass" not in shown and "disturbance.amplitude" not in shown
        assert "rms_error_mm" not in shown
    finally:
        plt.close(fig)


def test_curves_and_folded_axes_have_names_and_units():
    fig = sweep_figure(_frame(), _manifest("plant.object_mass", "disturbance.amplitude"),
                       "max_error_mm", x="plant.object_mass")
    try:
        assert {ax.get_xlabel() for ax in fig.axes} == {"true object mass [kg]"}
        assert {ax.get_ylabel() for ax in fig.axes} == {"max tool error [mm]"}
        legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
        assert "push amplitude = 30 N" in legend
    finally:
        plt.close(fig)
    frame = _frame()
    frame["noise.position_std"] = 1e-4  # a third axis: folded into the median
    manifest = _manifest("plant.object_mass", "disturbance.amplitude", "noise.position_std")
    fig = sweep_figure(frame[frame["controller"] == "pd"], manifest, "ss_error_mm_x",
                       x="plant.object_mass")
    try:
        assert fig.axes[0].get_ylabel() == "steady-state error in x [mm]"
        assert "position noise std [m]" in fig.get_suptitle()
    finally:
        plt.close(fig)


def test_every_numeric_schema_key_has_a_name_and_a_unit():
    keys = list(_numeric_keys())
    assert {"plant.object_mass", "faults.sensor_delay_steps", "controller.l1.k",
            "controller.l1.filter_bandwidth", "trunk.frequency"} <= set(keys)
    assert not [k for k in keys if k not in AXIS_LABELS], "keys missing from AXIS_LABELS"
    for key in keys:
        label = axis_label(key)
        assert UNIT.match(label) and not label.startswith(key), label
    for key, unit in ((k, schema_unit(k)) for k in AXIS_LABELS):
        if unit is not None:  # the table agrees with the docstrings where they give one
            assert AXIS_LABELS[key][1] == unit, (key, unit)
    expected = {"plant.object_mass": "true object mass [kg]",
                "disturbance.amplitude": "push amplitude [N]",
                "disturbance.frequency": "push frequency [Hz]",
                "faults.sensor_delay_steps": "sensor delay [control steps]",
                "noise.position_std": "position noise std [m]",
                "controller.expected_mass": "expected object mass [kg]",
                "controller.l1.k": "L1 filter gain K [1/s]"}
    assert {k: axis_label(k) for k in expected} == expected


def test_a_key_missing_from_the_table_shows_its_docstring_unit(monkeypatch):
    monkeypatch.delitem(AXIS_LABELS, "plant.object_mass")
    monkeypatch.delitem(AXIS_LABELS, "controller.wbc.trunk_kd")
    monkeypatch.delitem(AXIS_LABELS, "controller.l1.omega_range")
    assert axis_label("plant.object_mass") == "plant.object_mass [kg]"
    assert axis_label("controller.wbc.trunk_kd") == "controller.wbc.trunk_kd [1/s]"
    assert axis_label("controller.l1.omega_range") == "controller.l1.omega_range [-]"
    assert plot.axis_label("no.such.key") == "no.such.key"


def test_every_metric_column_has_a_name_and_a_unit():
    metrics = {"status": "ok", "message": "", "rms_error_mm": 1.0, "max_error_mm": 2.0,
               "ss_error_mm": [0.1, 0.2], "peak_effort": [10.0, 5.0],
               "settle_time_s": None, "effort_std": [0.1, 0.1], "final_time_s": 1.0,
               "warnings": [], "qp_failures": 0, "qp_solve_us": [20.0, 40.0],
               "qp_iterations": 5.0, "axes": ["x", "z"], "ss_error_norm_mm": 0.3,
               "peak_effort_ratio": 0.5, "min_normal_force_n": 30.0,
               "friction_violations": 0, "max_slip_mm": 0.0, "lift_offs": 0,
               "trunk_height_rms_mm": 0.4, "trunk_orientation_rms_deg": 0.1}
    columns = [*flatten_metrics(metrics), "ss_error_mm_0", "ss_error_mm_2"]  # 3-D task
    for column in columns:
        label = metric_label(column)
        assert UNIT.match(label) and column not in label, label
    assert metric_label("rms_error_mm") == "RMS tool error [mm]"
    assert metric_label("max_error_mm") == "max tool error [mm]"
    assert metric_label("ss_error_norm_mm") == "steady-state error [mm]"
    assert metric_label("ss_error_mm_z") == "steady-state error in z [mm]"
    assert metric_label("settle_time_s") == "settle time after the ramp ends [s]"
    assert metric_label("new_metric_mm") == "new_metric_mm [mm]"  # fallback: the suffix


def test_port_in_use_names_the_port_and_the_flag():
    with pytest.raises(PortInUseError) as info:
        _raise_start_error("port_in_use web 7123 [Errno 98] Address already in use")
    message = str(info.value)
    assert "web port 7123 is already in use" in message
    assert "--viz-port PORT" in message and "port=PORT" in message
    assert "reuse=True" not in message and info.value.port == 7123
    with pytest.raises(PortInUseError) as info:
        _raise_start_error("port_in_use zmq 6123 [Errno 98] Address already in use")
    assert "zmq port 6123 is already in use" in str(info.value)
    assert "zmq_port=" in str(info.value) and info.value.which == "zmq"


def test_port_in_use_from_a_real_server(tmp_path):
    pytest.importorskip("meshcat")
    from robots.viz.server import start_server

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(PortInUseError, match=rf"web port {port} is already in use.*"
                           r"`--viz-port PORT`.*`port=PORT`"):
            start_server(port=port, zmq_port=None, log_path=tmp_path / "a.log")
