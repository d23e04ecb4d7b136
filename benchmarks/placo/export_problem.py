"""Export our B1 + Z1 whole-body problem for the PlaCo side (run in OUR venv).

    .venv/bin/python benchmarks/placo/export_problem.py [--ticks 3000]

Writes, next to this file:

Both are generated (the same code writes the same files) and git-ignored.

* ``problem.json`` (small): the digest and root of our sources (compare.py checks it), the
  URDF (path, sha256), the joints locked and the tool point of the ``b1z1`` preset, the
  object mass of the controllers' model, frame names, the effort and position limits, the
  ``qp_wbc`` gains, the settled start configuration q0 of ``b1z1-reach`` and model facts at
  q0 (total mass, generalized gravity, diagonal of M,
  world positions of the tool and the feet) that ``bench_placo.py`` checks its own model
  against.
* ``replay.npz`` (generated, git-ignored): per tick of the same replays as
  ``benchmarks/bench_wbc.py`` (``b1z1-reach`` from tick 1000, ``b1z1-walk-carry`` from
  tick 0, ``l1pd``), the state (q, v), the stance, and the targets our ``qp_wbc`` wrote
  into its tasks that tick: the tool acceleration a_des, the trunk rows of a_ref (and the
  same as the trunk frame's world linear / angular acceleration, which is what a PlaCo
  frame task takes), the joints' a_ref, tau_ref, f_ref, the swing feet's accelerations;
  and our efforts, path and QP sizes, to compare solutions; and, at 7 replayed states of
  each replay, that replay's controller model (full M, nonlinear effects, gravity, frame
  positions and Jacobians, total mass, limits), which bench_placo.py checks its model
  against.

bench_placo.py cannot import l1wbc (its venv has Pinocchio 3.8, ours 4.1): this file is
the bridge.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
from compare import source_digest  # this folder's compare.py (standard library only)
from threadpoolctl import threadpool_limits

import wbc
from robots.library import PRESETS
from robots.urdf import keyframe, load_model, resolve, root_body
from scenarios import models
from scenarios.build import load_scenario
from scenarios.replay import replay

HERE = Path(__file__).resolve().parent
REPLAYS = (("standing", "b1z1-reach", 1000), ("walking", "b1z1-walk-carry", 0))
"""(key, scenario, first tick): the replays of benchmarks/bench_wbc.py."""


def model_facts(robot, q0: np.ndarray) -> dict:
    """What bench_placo.py checks its model against, at q0."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    gravity = pin.computeGeneralizedGravity(model, data, q0)
    mass = pin.crba(model, data, q0)
    frames = {name: data.oMf[robot.frame_id(name)].translation.tolist()
              for name in (*robot.contact_frames, robot.ee_frame)}
    return {"total_mass": float(pin.computeTotalMass(model)), "gravity_torque": gravity.tolist(),
            "mass_matrix_diagonal": np.diag(mass).tolist(), "frame_positions": frames}


CHECK_STATES = 7
"""Replayed states per replay at which bench_placo.py compares its model with ours."""


def symmetric(m: np.ndarray) -> np.ndarray:
    """The full matrix from its upper triangle (what ``pin.crba`` fills)."""
    return np.triu(m) + np.triu(m, 1).T


def model_states(robot, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    """Our model at a few replayed states (rows of ``q``, ``v``): the full mass matrix, the
    nonlinear effects (Coriolis, centrifugal, gravity), the generalized gravity, and the
    world positions and LOCAL_WORLD_ALIGNED Jacobians of the feet, the tool and the trunk.
    Unlike the facts at q0 (where most arm joints sit at 0 with no gravity torque), these
    see a flipped joint axis or a changed inertia product."""
    model = robot.model
    data = model.createData()
    names = [*robot.contact_frames, robot.ee_frame, root_body(model)]
    ids = [model.getFrameId(name) for name in names]
    out: dict[str, list] = {"M": [], "nle": [], "gravity": [], "position": [], "jacobian": []}
    for qi, vi in zip(q, v, strict=True):
        out["M"].append(symmetric(pin.crba(model, data, qi)))
        out["nle"].append(pin.rnea(model, data, qi, vi, np.zeros(model.nv)).copy())
        out["gravity"].append(pin.computeGeneralizedGravity(model, data, qi).copy())
        pin.computeJointJacobians(model, data, qi)
        pin.updateFramePlacements(model, data)
        out["position"].append([data.oMf[f].translation.copy() for f in ids])
        out["jacobian"].append([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)
                                for f in ids])
    return {f"check_{k}": np.asarray(x) for k, x in out.items()}


def trunk_world_acceleration(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                             a_base: np.ndarray, frame: int) -> np.ndarray:
    """(linear classical, angular) world acceleration (6,) of ``frame`` (on the root joint)
    when the root joint's acceleration is ``a_base`` (6,, local, Pinocchio's convention)."""
    a = np.zeros(model.nv)
    a[:6] = a_base
    pin.forwardKinematics(model, data, q, v, a)
    linear = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    angular = pin.getFrameAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    return np.concatenate([linear.linear, angular.angular])


def record(scenario: str, ticks: int, offset: int) -> dict[str, np.ndarray]:
    """Replay ``ticks`` states of an ``l1pd`` run as bench_wbc.tick_phases does (both through
    :func:`scenarios.replay.replay`), and record what each tick's QP was asked."""
    run = replay(load_scenario(scenario, [f"duration={(ticks + offset) / 1000 + 0.01}"]))
    robot, alloc = run.robot, run.allocator
    model, data = robot.model, robot.model.createData()
    trunk = model.getFrameId(root_body(model))
    nf, na = len(robot.contact_frames), robot.na
    out = {name: np.full((ticks, *shape), np.nan) for name, shape in (
        ("q", (model.nq,)), ("v", (model.nv,)), ("tool_acc", (3,)), ("trunk_acc", (6,)),
        ("trunk_world_acc", (6,)), ("joint_acc", (na,)), ("tau_ref", (na,)),
        ("f_ref", (3 * nf,)), ("swing_acc", (nf, 3)), ("tau", (na,)))}
    out["stance"] = np.zeros((ticks, nf), dtype=bool)
    paths = []
    for i, (_, kin, result) in enumerate(run.ticks(offset, offset + ticks)):
        q, v = kin.q, kin.v
        paths.append(result.info.get("path", "qp"))
        out["q"][i], out["v"][i] = q, v
        out["tool_acc"][i] = alloc.tool_task.target
        out["trunk_acc"][i] = alloc.trunk_task.target
        out["trunk_world_acc"][i] = trunk_world_acceleration(model, data, q, v,
                                                             alloc.trunk_task.target, trunk)
        out["joint_acc"][i] = alloc.posture_task.target
        out["tau_ref"][i] = alloc.effort_task.target
        out["f_ref"][i] = np.concatenate([c.target for c in alloc.feet])
        out["stance"][i] = [c.active for c in alloc.feet]
        for swing in alloc.swing_tasks:
            if swing.target is not None and not swing.contact.active:
                out["swing_acc"][i, swing.contact.index] = swing.target
        out["tau"][i] = result.tau
    out["path"] = np.array(paths)
    check = np.linspace(0, ticks - 1, CHECK_STATES).round().astype(int)
    out["check_tick"] = check
    out |= model_states(robot, out["q"][check], out["v"][check])
    out["check_total_mass"] = np.array(pin.computeTotalMass(model))
    out["check_effort_limit"] = np.asarray(robot.effort_limit, float)
    out["check_position_limits"] = np.array([np.asarray(model.lowerPositionLimit)[7:],
                                             np.asarray(model.upperPositionLimit)[7:]])
    qp = alloc.formulation_qp()  # the last tick's QP, for its sizes (the report)
    out["qp_sizes"] = np.array([qp.H.shape[0], qp.A.shape[0], qp.C.shape[0],
                                int(np.isfinite(qp.lb).sum() + np.isfinite(qp.ub).sum())])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--out", type=Path, default=HERE)
    args = parser.parse_args()
    s = load_scenario("b1z1-reach", [])
    spec = PRESETS["b1z1"]
    robot = models.controller_robot(s)
    q0 = models.initial_configuration(s)
    urdf = resolve(spec.urdf, "robot.urdf")
    full = load_model(spec)
    q_full = keyframe(full, spec)
    locked = {name: float(q_full[full.idx_qs[full.getJointId(name)]])
              for name in spec.locked_joints}
    model = robot.model
    joints = [model.names[j] for j in range(2, model.njoints)]
    root = Path(wbc.__file__).resolve().parent.parent
    problem = {
        "l1wbc": {"root": str(root), "sources_sha256": source_digest(root)},
        "urdf": {"path": str(urdf), "relative": spec.urdf,
                 "sha256": hashlib.sha256(urdf.read_bytes()).hexdigest()},
        "locked_joints": locked,
        "tool": {"frame": robot.ee_frame, "parent": spec.tool_frame,
                 "offset": list(spec.tool_offset), "object_mass": s.controller.expected_mass},
        "trunk_frame": root_body(model),
        "feet": list(robot.contact_frames),
        "check_frames": [*robot.contact_frames, robot.ee_frame, root_body(model)],
        "joints": joints,
        "nq": model.nq, "nv": model.nv,
        "effort_limit": robot.effort_limit.tolist(),
        "position_limits": [np.asarray(model.lowerPositionLimit)[7:].tolist(),
                            np.asarray(model.upperPositionLimit)[7:].tolist()],
        "gravity": s.plant.gravity,
        "control_period": s.controller.control_period,
        "gains": dataclasses.asdict(s.controller.wbc),
        "walking_force_weight": load_scenario("b1z1-walk-carry", []).gait.mpc.tracking_weight,
        "q0": q0.tolist(),
        "at_q0": model_facts(robot, q0),
        "replays": {key: {"scenario": name, "first_tick": offset}
                    for key, name, offset in REPLAYS},
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "problem.json").write_text(json.dumps(problem, indent=1) + "\n")
    arrays = {}
    with threadpool_limits(limits=1, user_api="blas"):
        for key, name, offset in REPLAYS:
            for field, values in record(name, args.ticks, offset).items():
                arrays[f"{key}/{field}"] = values
            names, counts = np.unique(arrays[f"{key}/path"], return_counts=True)
            paths = dict(zip(names, counts, strict=True))
            print(f"{key} ({name}, ticks {offset}..{offset + args.ticks - 1}): paths "
                  + ", ".join(f"{p} {int(n)}" for p, n in sorted(paths.items()))
                  + f"; QP n, n_eq, n_in, finite bounds = {arrays[f'{key}/qp_sizes'].tolist()}")
    np.savez_compressed(args.out / "replay.npz", **arrays)
    print(f"wrote {args.out / 'problem.json'} and {args.out / 'replay.npz'} "
          f"(l1wbc from {root})")


if __name__ == "__main__":
    main()
