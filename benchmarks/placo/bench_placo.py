"""PlaCo 0.10.2's C++ DynamicsSolver on our B1 + Z1 whole-body tick, side by side with qp_wbc.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 /tmp/placo-venv/bin/python \
        benchmarks/placo/bench_placo.py [--ticks 3000] [--repeats 3] [--json FILE]

Run with the PlaCo venv's python (``setup_venv.sh``); it does not import l1wbc. It reads
``problem.json`` and ``replay.npz`` written by ``export_problem.py`` (run in our venv), so
both sides use the same URDF, q, frames and masses, and the same replayed states.

The robot: example-robot-data's ``b1-z1.urdf`` (the ``b1z1`` preset's file, checked by
sha256) rewritten into a temporary folder without visual and collision elements, the
gripper joint made fixed at the keyframe angle (as our reduced model locks it), and a
``tool`` link fixed 0.12 m ahead of ``gripperStator`` carrying the controllers' expected
object mass (our tool frame and object). The model is checked against ours (at q0 and at
replayed states: total mass, full M, nonlinear effects, gravity, frame positions and
Jacobians, limits; ``check_model``) before anything is timed; any difference is fatal.

The problem, per tick, on PlaCo's x = [qdd (nv = 24); f (3 per active contact)]:

* a unilateral point contact per stance foot (friction pyramid |f_t| <= mu f_z with
  mu = 0.6 / sqrt 2: our inscribed pyramid exactly), with its foot position task hard
  and kp = kd = 0, i.e. J_c qdd + Jdot_c v = 0 as in ours;
* soft tasks with our weights and, each tick, our qp_wbc's own targets of that tick
  (kp = kd = 0, the target acceleration as ``ddtarget``): the tool point (3 rows, weight
  1), the trunk frame (position + orientation, 6 rows, weight 1), the 18 joints (weight
  1e-2), the 18 efforts towards tau_ref (a torque task, weight 1e-6; PlaCo's own torque
  regularization towards 0 switched off), the contact forces towards 0 (weight 1e-5);
  walking: a soft position task (weight 10) per swing foot;
* PlaCo's floating-base equation (tau[:6] = 0), torque limits (URDF), joint limits
  (PlaCo's velocity-based form, dt = 1 ms, safe acceleration ``--qdd-safe`` 100 rad/s^2:
  with PlaCo's default of 1 rad/s^2 a trotting calf at touchdown makes the QP
  infeasible), gravity.

Timed per tick: ``robot.update_kinematics()`` + ``solver.solve(True)``; setting the state
and the targets from Python is timed apart (the ``targets`` column). BLAS on one thread.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import placo

HERE = Path(__file__).resolve().parent


# -- the robot ---------------------------------------------------------------------------

def find_urdf(problem: dict) -> Path:
    """Our URDF file if it is readable here, else this venv's example-robot-data copy;
    either must have the sha256 that export_problem.py recorded."""
    candidates = [Path(problem["urdf"]["path"])]
    for entry in sys.path:
        candidates.append(Path(entry) / "cmeel.prefix" / "share" / "example-robot-data"
                          / "robots" / problem["urdf"]["relative"])
    for path in candidates:
        if path.is_file():
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
            if digest == problem["urdf"]["sha256"]:
                return path
            print(f"skipping {path}: sha256 {digest} differs from ours", file=sys.stderr)
    raise SystemExit("no copy of our b1-z1.urdf with the same sha256 found")


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _matrix_rpy(m: np.ndarray) -> tuple[float, float, float]:
    return (math.atan2(m[2, 1], m[2, 2]), math.asin(-max(-1.0, min(1.0, m[2, 0]))),
            math.atan2(m[1, 0], m[0, 0]))


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def stripped_urdf(source: Path, problem: dict, folder: Path) -> Path:
    """``source`` without visual / collision / transmission / gazebo elements, the locked
    joints fixed at their angles, and the tool link with the object mass; written to
    ``folder/robot.urdf``."""
    tree = ET.parse(source)
    root = tree.getroot()
    for parent in list(root.iter()):
        for child in list(parent):
            if child.tag in ("visual", "collision", "transmission", "gazebo"):
                parent.remove(child)
    for joint in root.findall("joint"):
        name = joint.get("name")
        if name not in problem["locked_joints"]:
            continue
        angle = problem["locked_joints"][name]
        origin = joint.find("origin")
        if origin is None:
            origin = ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
        axis_el = joint.find("axis")
        axis = np.array([float(x) for x in (axis_el.get("xyz") if axis_el is not None
                                            else "1 0 0").split()])
        if joint.get("type") in ("revolute", "continuous") and angle != 0.0:
            rpy = np.array([float(x) for x in origin.get("rpy", "0 0 0").split()])
            rotation = _rpy_matrix(rpy) @ _axis_rotation(axis, angle)
            origin.set("rpy", " ".join(repr(x) for x in _matrix_rpy(rotation)))
        elif joint.get("type") == "prismatic" and angle != 0.0:
            xyz = np.array([float(x) for x in origin.get("xyz", "0 0 0").split()])
            rpy = np.array([float(x) for x in origin.get("rpy", "0 0 0").split()])
            xyz = xyz + _rpy_matrix(rpy) @ (angle * axis / np.linalg.norm(axis))
            origin.set("xyz", " ".join(repr(x) for x in xyz))
        joint.set("type", "fixed")
        for tag in ("axis", "limit", "dynamics", "safety_controller", "calibration", "mimic"):
            for element in joint.findall(tag):
                joint.remove(element)
    tool = problem["tool"]
    link = ET.SubElement(root, "link", name=tool["frame"])
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(float(tool["object_mass"])))
    ET.SubElement(inertial, "inertia", ixx="0", ixy="0", ixz="0", iyy="0", iyz="0", izz="0")
    joint = ET.SubElement(root, "joint", name=f"{tool['frame']}_fixed", type="fixed")
    ET.SubElement(joint, "origin", xyz=" ".join(repr(float(x)) for x in tool["offset"]),
                  rpy="0 0 0")
    ET.SubElement(joint, "parent", link=tool["parent"])
    ET.SubElement(joint, "child", link=tool["frame"])
    path = folder / "robot.urdf"
    tree.write(path, encoding="utf-8", xml_declaration=True)
    return path


MODEL_TOLERANCES = {
    "total_mass_kg": 1e-9, "gravity_torque_nm": 1e-8, "nonlinear_effects_nm": 1e-8,
    "mass_matrix": 1e-9, "frame_position_m": 1e-9, "frame_jacobian": 1e-9,
    "effort_limit_nm": 1e-12, "position_limit_rad": 1e-12,
}
"""Largest difference allowed between PlaCo's model and ours (same URDF, same floating
point up to summation order: the measured differences are ~1e-13 or 0)."""


def _symmetric(m: np.ndarray) -> np.ndarray:
    return np.triu(m) + np.triu(m, 1).T


def _max_abs(a, b) -> float:
    return float(np.abs(np.asarray(a, float) - np.asarray(b, float)).max())


def check_model(robot: placo.RobotWrapper, problem: dict, replay) -> dict:
    """PlaCo's model against ours; raises SystemExit, naming what differs, if it is not the
    same robot. At q0 (problem.json): total mass, generalized gravity, diag M, and the
    feet's and the tool's positions through PlaCo's own kinematics. At the 7 replayed
    states per replay that export_problem.py recorded with that replay's controller model
    (replay.npz): the full M, the nonlinear effects at the replayed v, the gravity, and the
    positions and Jacobians of the feet, the tool and the trunk; and the total mass, the
    effort and the position limits. The report holds the largest difference of each."""
    model = robot.model
    names = [model.names[j] for j in range(2, model.njoints)]
    if (names != problem["joints"] or model.nv != problem["nv"]
            or model.nq != problem["nq"]):
        raise SystemExit(f"joint layout differs: {names} (nq {model.nq}, nv {model.nv}) vs "
                         f"ours {problem['joints']} (nq {problem['nq']}, nv {problem['nv']})")
    data = model.createData()
    q0 = np.array(problem["q0"])
    robot.state.q = q0
    robot.state.qd = np.zeros(model.nv)
    robot.update_kinematics()
    ours = problem["at_q0"]
    worst = dict.fromkeys(MODEL_TOLERANCES, 0.0)

    def note(name: str, value: float) -> None:
        worst[name] = max(worst[name], value)

    note("total_mass_kg", abs(robot.total_mass() - ours["total_mass"]))
    note("gravity_torque_nm",
         _max_abs(pin.computeGeneralizedGravity(model, data, q0), ours["gravity_torque"]))
    note("mass_matrix", _max_abs(np.diag(pin.crba(model, data, q0)),
                                 ours["mass_matrix_diagonal"]))
    for name, position in ours["frame_positions"].items():
        note("frame_position_m", float(np.linalg.norm(
            robot.get_T_world_frame(name)[:3, 3] - np.array(position))))
    note("effort_limit_nm", _max_abs(np.asarray(model.effortLimit)[6:], problem["effort_limit"]))
    note("position_limit_rad", max(
        _max_abs(np.asarray(model.lowerPositionLimit)[7:], problem["position_limits"][0]),
        _max_abs(np.asarray(model.upperPositionLimit)[7:], problem["position_limits"][1])))
    frames = [model.getFrameId(name) for name in problem["check_frames"]]
    if any(f >= model.nframes for f in frames):
        raise SystemExit(f"PlaCo's model lacks one of the frames {problem['check_frames']}")
    states = 0
    for key in problem["replays"]:
        if f"{key}/check_M" not in replay.files:
            raise SystemExit("replay.npz holds no model-check states: rerun export_problem.py")
        c = {name.split("/check_", 1)[1]: replay[name] for name in replay.files
             if name.startswith(f"{key}/check_")}
        note("total_mass_kg", abs(robot.total_mass() - float(c["total_mass"])))
        note("effort_limit_nm", _max_abs(np.asarray(model.effortLimit)[6:], c["effort_limit"]))
        note("position_limit_rad", max(
            _max_abs(np.asarray(model.lowerPositionLimit)[7:], c["position_limits"][0]),
            _max_abs(np.asarray(model.upperPositionLimit)[7:], c["position_limits"][1])))
        for s, tick in enumerate(c["tick"]):
            q, v = replay[f"{key}/q"][tick], replay[f"{key}/v"][tick]
            note("mass_matrix", _max_abs(_symmetric(pin.crba(model, data, q)), c["M"][s]))
            note("nonlinear_effects_nm",
                 _max_abs(pin.rnea(model, data, q, v, np.zeros(model.nv)), c["nle"][s]))
            note("gravity_torque_nm",
                 _max_abs(pin.computeGeneralizedGravity(model, data, q), c["gravity"][s]))
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            for k, f in enumerate(frames):
                note("frame_position_m", float(np.linalg.norm(
                    data.oMf[f].translation - c["position"][s][k])))
                note("frame_jacobian", _max_abs(
                    pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED),
                    c["jacobian"][s][k]))
            states += 1
    bad = {name: value for name, value in worst.items() if not value <= MODEL_TOLERANCES[name]}
    if bad:
        raise SystemExit(f"PlaCo's model is not ours: {bad} exceed {MODEL_TOLERANCES} "
                         f"(all: {worst})")
    return {"total_mass_kg": robot.total_mass(), "states": 1 + states,
            **{f"{name}_max_diff": value for name, value in worst.items()}}


# -- the problem -------------------------------------------------------------------------

class Tick:
    """PlaCo's DynamicsSolver holding our tasks; :meth:`set` writes one replayed tick."""

    def __init__(self, robot: placo.RobotWrapper, problem: dict, qdd_safe: float) -> None:
        g = problem["gains"]
        self.robot, self.problem = robot, problem
        solver = self.solver = placo.DynamicsSolver(robot)
        solver.dt = problem["control_period"]
        solver.enable_torque_limits(True)
        solver.enable_joint_limits(True)
        for name in problem["joints"]:  # PlaCo's default 1 rad/s^2 cannot stop a trotting
            solver.set_qdd_safe(name, qdd_safe)  # calf at touchdown: infeasible QPs
        solver.torque_cost = 0.0  # the torque task below regularizes towards tau_ref
        self.feet, self.contacts = [], []
        for name in problem["feet"]:
            task = solver.add_position_task(name, np.zeros(3))
            task.configure(name, "hard")
            task.kp, task.kd = 0.0, 0.0
            contact = solver.add_unilateral_point_contact(task)
            contact.mu = g["friction"] / math.sqrt(2.0)  # our inscribed pyramid
            contact.weight_forces = g["force_weight"]
            self.feet.append(task)
            self.contacts.append(contact)
        self.stance = np.ones(len(self.feet), dtype=bool)
        self.tool = solver.add_position_task(problem["tool"]["frame"], np.zeros(3))
        self.tool.configure("tool", "soft", g["tool_weight"])
        self.tool.kp, self.tool.kd = 0.0, 0.0
        trunk = solver.add_frame_task(problem["trunk_frame"], np.eye(4))
        trunk.configure("trunk", "soft", g["trunk_weight"], g["trunk_weight"])
        self.trunk_position, self.trunk_orientation = trunk.position(), trunk.orientation()
        for task in (self.trunk_position, self.trunk_orientation):
            task.kp, task.kd = 0.0, 0.0
        self.joints = solver.add_joints_task()
        self.joints.configure("posture", "soft", g["posture_weight"])
        self.joints.kp, self.joints.kd = 0.0, 0.0
        self.torques = solver.add_torque_task()
        self.torques.configure("effort", "soft", g["effort_weight"])
        self.names = problem["joints"]
        for name in self.names:
            self.joints.set_joint(name, 0.0, 0.0, 0.0)
            self.torques.set_torque(name, 0.0, 0.0, 0.0)
        self.swing_weight = g["swing_weight"]

    def set(self, r: dict, i: int) -> None:
        """State and targets of replayed tick ``i``."""
        robot = self.robot
        robot.state.q = r["q"][i]
        robot.state.qd = r["v"][i]
        stance = r["stance"][i]
        for k, (task, contact) in enumerate(zip(self.feet, self.contacts, strict=True)):
            down = bool(stance[k])
            swing = r["swing_acc"][i, k]
            if down != self.stance[k]:
                contact.active = down
                if down:
                    task.configure(task.name, "hard")
                self.stance[k] = down
            if not down:
                has_target = not np.isnan(swing[0])
                task.configure(task.name, "soft", self.swing_weight if has_target else 0.0)
                task.ddtarget_world = swing if has_target else np.zeros(3)
        self.tool.ddtarget_world = r["tool_acc"][i]
        self.trunk_position.ddtarget_world = r["trunk_world_acc"][i, :3]
        self.trunk_orientation.domega_world = r["trunk_world_acc"][i, 3:]
        joint_acc, tau_ref = r["joint_acc"][i], r["tau_ref"][i]
        for j, name in enumerate(self.names):
            self.joints.set_joint(name, 0.0, 0.0, joint_acc[j])
            self.torques.set_torque(name, tau_ref[j], 0.0, 0.0)

    def solve(self):
        self.robot.update_kinematics()
        return self.solver.solve(True)


def _wait_for(slot: float) -> None:
    """bench_wbc.py's pacing (this venv cannot import it): sleep to within 0.3 ms of
    ``slot`` (perf_counter seconds), then spin; a late tick starts at once."""
    while slot - time.perf_counter() > 3e-4:
        time.sleep(1e-4)
    while time.perf_counter() < slot:
        pass


def run_variant(tick: Tick, r: dict, ticks: int, warmup: int,
                period: float | None = None) -> dict[str, np.ndarray]:
    """One pass over the replay: per-tick times [us] and the solutions' efforts; with a
    ``period`` [s], each tick starts at its slot of it on the wall clock."""
    for i in range(min(warmup, ticks)):
        tick.set(r, i)
        tick.solve()
    solve_us, target_us = np.empty(ticks), np.empty(ticks)
    tau = np.empty((ticks, len(tick.names)))
    base = np.empty(ticks)
    failed: list[int] = []
    clock = time.perf_counter
    origin = clock()
    for i in range(ticks):
        if period is not None:
            _wait_for(origin + i * period)
        start = clock()
        tick.set(r, i)
        mid = clock()
        result = tick.solve()
        end = clock()
        target_us[i], solve_us[i] = 1e6 * (mid - start), 1e6 * (end - mid)
        if result.success:
            tau[i] = result.tau[6:]
            base[i] = np.abs(result.tau[:6]).max()
        else:
            failed.append(i)
            tau[i], base[i] = np.nan, np.nan
    return {"tick": solve_us, "targets": target_us, "tau": tau, "base": base,
            "failed": failed}


def problem_size(tick: Tick) -> dict:
    p = tick.solver.problem
    out = {}
    for name in ("n_variables", "n_equalities", "n_inequalities", "determined_variables",
                 "free_variables", "slack_variables", "sparse_elimination_used"):
        value = getattr(p, name, None)
        out[name] = value() if callable(value) else value
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=3000, help="replayed ticks per pass")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--qdd-safe", type=float, default=100.0,
                        help="PlaCo's safe joint acceleration for its joint limits [rad/s^2]")
    parser.add_argument("--problem", type=Path, default=HERE / "problem.json")
    parser.add_argument("--replay", type=Path, default=HERE / "replay.npz")
    parser.add_argument("--json", metavar="FILE", help="also write the summary as JSON")
    parser.add_argument("--pace", action="store_true",
                        help="start each tick at its control period's slot "
                        "(as bench_wbc.py --pace)")
    args = parser.parse_args()
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        if os.environ.get(var) != "1":
            print(f"warning: {var} is not 1", file=sys.stderr)
    problem = json.loads(args.problem.read_text())
    replay = np.load(args.replay)
    with tempfile.TemporaryDirectory(prefix="placo-b1z1-") as folder:
        urdf = stripped_urdf(find_urdf(problem), problem, Path(folder))
        robot = placo.RobotWrapper(str(urdf), placo.Flags.ignore_collisions)
    model_check = check_model(robot, problem, replay)
    print(f"placo {placo.__file__.split('/site-packages/')[0]}, pinocchio {pin.__version__}, "
          f"python {platform.python_version()}, {platform.machine()}")
    print("model vs ours (q0 and replayed states): "
          + ", ".join(f"{k} {v:.3g}" for k, v in model_check.items()))
    print(f"{args.ticks} ticks, median of {args.repeats} repeats; times per tick [us]; "
          "tick = update_kinematics + solve(True)")
    summary: dict = {"model_check": model_check}
    print(f"\n{'variant':10s} {'median':>8s} {'p99':>8s} {'targets':>8s} {'failed':>6s} "
          f"{'|tau - ours| med':>16s} {'max |tau_base|':>14s}")
    for key in ("standing", "walking"):
        r = {name.split("/", 1)[1]: replay[name] for name in replay.files
             if name.startswith(key + "/")}
        ticks = min(args.ticks, len(r["q"]))
        tick = Tick(robot, problem, args.qdd_safe)
        period = float(problem["control_period"]) if args.pace else None
        runs = [run_variant(tick, r, ticks, args.warmup, period)
                for _ in range(args.repeats)]
        median = statistics.median(float(np.median(x["tick"])) for x in runs)
        p99 = statistics.median(float(np.percentile(x["tick"], 99)) for x in runs)
        targets = statistics.median(float(np.median(x["targets"])) for x in runs)
        diff = np.abs(runs[0]["tau"] - r["tau"][:ticks]).max(axis=1)
        print(f"{key:10s} {median:8.1f} {p99:8.1f} {targets:8.1f} {len(runs[0]['failed']):6d} "
              f"{np.nanmedian(diff):13.3g} Nm {np.nanmax(runs[0]['base']):11.2g} Nm")
        tick.set(r, 0)  # a representative size (walking: the first tick stands on four feet)
        tick.solve()
        size = problem_size(tick)
        summary[key] = {"median_us": median, "p99_us": p99, "targets_median_us": targets,
                        "failed_ticks": runs[0]["failed"], "ticks": ticks,
                        "tau_diff_to_ours_median_nm": float(np.nanmedian(diff)),
                        "problem": size}
        print(f"{'':10s} PlaCo problem at tick 0: "
              + ", ".join(f"{k} {v}" for k, v in size.items()))
        if key == "walking":
            on_two = np.flatnonzero(r["stance"][:ticks].sum(axis=1) == 2)
            if not on_two.size:
                continue
            two = int(on_two[0])
            tick.set(r, two)
            tick.solve()
            size = problem_size(tick)
            summary[key]["problem_two_feet"] = size
            print(f"{'':10s} on two feet (tick {two}): "
                  + ", ".join(f"{k} {v}" for k, v in size.items()))
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
