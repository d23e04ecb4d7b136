"""Small hand-simulated rollouts for the viewer's tests and screenshots.

These are NOT the paper's controllers (the scenario runner produces those): a Cartesian
PD through J^T (K_p = 1000 N/m, K_d = 100 N s/m, the paper's gains) with and without
exact gravity compensation, on the paper's plant and command (docs/paper.md). The
PD sags by about (m_a l_a + m_o) g / K_p, the compensated one does not, which makes the
two robots visibly different in a scene.
"""

from __future__ import annotations

import numpy as np

from robots.planar_arm import PlanarArmParams, planar_arm
from robots.plant import Plant
from scenarios.log import RunLog

KP, KD = 1000.0, 100.0
"""Cartesian PD gains per axis [N/m, N s/m]."""


def command(t: float, start: np.ndarray, delta=(0.20, 0.05), t0: float = 1.0,
            t1: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """Commanded (x_e, z_e) [m] and its velocity [m/s]: hold, ramp by delta over [t0, t1]."""
    s = float(np.clip((t - t0) / (t1 - t0), 0.0, 1.0))
    rate = np.asarray(delta) / (t1 - t0) if t0 < t < t1 else np.zeros(2)
    return start + s * np.asarray(delta), rate


def demo_log(controller: str = "pd", object_mass: float = 10.0, duration: float = 10.0,
             dt: float = 1e-3, push_amplitude: float = 0.0, push_frequency: float = 1.0,
             name: str = "viz-demo", ramp: tuple[float, float] = (1.0, 3.0)) -> RunLog:
    """Simulate ``controller`` (``"pd"`` or ``"pd_gcomp"``) and return its RunLog; the
    command ramps over ``ramp`` = (start, end) [s]."""
    if controller not in ("pd", "pd_gcomp"):
        raise ValueError(f"demo controllers are 'pd' and 'pd_gcomp', got {controller!r}")
    params = PlanarArmParams(object_mass=object_mass)
    robot = planar_arm(params)
    q0 = np.array([0.0, np.deg2rad(30.0)])
    start = robot.task_kinematics(q0, np.zeros(2)).position

    def push(t: float) -> np.ndarray:
        return np.array([push_amplitude * np.sin(2 * np.pi * push_frequency * t), 0.0, 0.0])

    plant = Plant(robot, q0, push=push if push_amplitude else None, substeps=1)
    n = int(round(duration / dt)) + 1
    rows: dict[str, list] = {k: [] for k in ("t", "q", "v", "X", "r", "r_pd", "u", "tau",
                                             "push", "ee")}
    ctrl_robot = planar_arm(params)
    for k in range(n):
        t = k * dt
        q, v = plant.state.q, plant.state.v
        kin = ctrl_robot.kinematics(q, v)
        r, rdot = command(t, start, t0=ramp[0], t1=ramp[1])
        u = KP * (r - kin.task.position) + KD * (rdot - kin.task.velocity)
        tau = kin.task.jacobian.T @ u
        if controller == "pd_gcomp":
            tau = tau + ctrl_robot.gravity(q)
        ee = kin.position(ctrl_robot.ee_frame_id)
        for key, value in (("t", t), ("q", q), ("v", v), ("X", kin.task.state), ("r", r),
                           ("r_pd", np.ravel(np.column_stack([r, rdot]))), ("u", u),
                           ("tau", tau), ("push", push(t)), ("ee", ee)):
            rows[key].append(np.array(value, dtype=float))
        if k < n - 1:
            plant.step(tau, dt)
    arrays = {key: np.array(values) for key, values in rows.items()}
    arrays["u_applied"] = arrays["u"].copy()
    arrays["X_measured"] = arrays["X"].copy()
    arrays["sigma"] = np.zeros((n, 0))
    plant_table = {f: getattr(params, f) for f in ("base_mass", "arm_mass", "arm_length",
                                                   "arm_com_ratio", "object_mass", "gravity")}
    scenario = {"name": name, "duration": duration, "plant": plant_table,
                "controllers": [controller]}
    return RunLog(controller=controller, scenario=scenario, arrays=arrays)


def demo_logs(**kwargs) -> list[RunLog]:
    """The two demo rollouts ``pd`` and ``pd_gcomp`` with the same settings."""
    return [demo_log("pd", **kwargs), demo_log("pd_gcomp", **kwargs)]


__all__ = ["command", "demo_log", "demo_logs"]


def main(argv: list[str] | None = None) -> int:
    """``python -m scenarios.viz_demo --html F [--png P --at T] [--logs a.npz b.npz]``."""
    import argparse

    from robots.viz import export_html
    from robots.viz.browser import screenshot

    parser = argparse.ArgumentParser(description="Export (and screenshot) a replay.")
    parser.add_argument("--html", required=True, help="HTML file to write")
    parser.add_argument("--png", help="screenshot to write (needs playwright + chromium)")
    parser.add_argument("--at", type=float, default=None, help="simulated time shown [s]")
    parser.add_argument("--logs", nargs="*", help="RunLog npz files (default: demo runs)")
    parser.add_argument("--object-mass", type=float, default=10.0, help="demo m_o [kg]")
    parser.add_argument("--duration", type=float, default=10.0, help="demo length [s]")
    parser.add_argument("--size", default="800x600", help="screenshot WIDTHxHEIGHT [px]")
    args = parser.parse_args(argv)
    if args.logs:
        logs = [RunLog.load(p) for p in args.logs]
    else:
        logs = demo_logs(object_mass=args.object_mass, duration=args.duration,
                         name="paper-fig5-demo")
    html = export_html(logs, args.html)
    print(f"{html} ({html.stat().st_size / 1e6:.2f} MB)")
    if args.png:
        width, height = (int(v) for v in args.size.split("x"))
        png = screenshot(html, args.png, at=args.at, width=width, height=height)
        print(f"{png} ({png.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
