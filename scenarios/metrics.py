"""Scalar metrics of one run (what ``metrics.json`` stores and the tables print).

All errors are end-effector position errors P_e - r in the world frame:

* ``rms_error_mm`` / ``max_error_mm``: RMS / max of the Euclidean error over the run;
* ``ss_error_mm``: "steady-state" error, the mean |error| per task axis over the last
  ``STEADY_WINDOW_S`` of the run, i.e. over [duration - 2 s, duration]. Null (NaN) when
  that window is not steady: the run stopped before it, or it starts before the command
  ends (``command.t_end``); a warning then says so;
* ``peak_effort``: max |effort| per actuator over the run [N, N m];
* ``settle_time_s``: settle time AFTER THE RAMP ENDS: the time from ``command.t_end``
  (not from t = 0) until the Euclidean error enters ``SETTLE_BAND_M`` for good. Null when
  it never does, or when it does with less than ``SETTLE_HOLD_S`` of the run left to
  show that it stays (a warning then says so);
* ``warnings``: why a metric above is null although the run finished;
* ``effort_std``: standard deviation of each effort over the steady window [N, N m]
  (with a constant command and no push, this is the effort noise that measurement
  noise causes);
* QP runs add ``qp_failures``, ``qp_solve_us`` (median, p99), ``qp_iterations`` and
  ``qp_paths`` (ticks per solve path: ``reference`` and ``equality``, the exact shortcuts
  of :mod:`wbc.qp.shortcuts`, ``qp``, the backend, ``none`` when no QP was built);
* runs with ``qp_wbc``'s force MPC add ``mpc_plans`` (plans that arrived) and
  ``mpc_failures`` (of them, those the MPC failed to solve), with one warning when any;
* every run adds ``axes`` (task axis names), ``ss_error_norm_mm`` (mean Euclidean error
  over the steady window), ``peak_effort_ratio`` (the largest max |effort| / limit over
  the actuators; 0 when no actuator has a limit) and ``steady_saturation`` (the largest
  share, over the actuators, of the steady window's ticks on which an actuator's effort
  is within 1 % of its limit; null without a steady window or limits), with a warning
  naming the actuator when it is at least ``SATURATED_SHARE``: the steady error is then
  what the limit leaves, not what the controller achieves; ``steady_oscillation_mm`` (half
  the 2-98 % swing of the tool error about its steady mean, on its widest axis; null
  without a steady window or for a periodically driven run), with a warning when it is a
  limit cycle (:mod:`scenarios.oscillation`); ``status`` then reads ``ok, limit cycle``, or
  with an actuator on its limit ``ok, on a limit`` (the run's own status stays ``ok``);
* robots with ground contacts add ``min_normal_force_n`` (smallest normal force of a
  stance foot, over the run), ``friction_violations`` (control ticks on which some stance
  foot's tangential force exceeded mu times its normal force by more than 1 %),
  ``max_slip_mm`` (largest cumulative slip of a foot), ``lift_offs`` (feet that lost
  contact), and the trunk's RMS errors against its reference (the start pose plus the
  scenario's sway; on shaped ground the reference the run logged, which follows the
  ground), ``trunk_height_rms_mm`` and ``trunk_orientation_rms_deg`` (roll and
  pitch, Euclidean), and ``stance_share`` (per foot, the share of the ticks it stood);
* runs of the whole-body QP on a legged robot add ``max_force_jump_n`` (the largest change,
  from one tick to the next, of a foot's contact force in the QP's solution, Euclidean
  [N]), ``max_force_jump_ratio`` (that over the mean total vertical force of the
  solution, i.e. the weight the feet carry) and ``max_force_jump_time_s`` (when);
* walking runs add the trunk against its commanded path (:mod:`wbc.legged.velocity`):
  ``commanded_distance_m`` (the path's length over the run), ``walked_distance_m`` (how far
  along the path the trunk ended: the path's length up to its point nearest the trunk's
  final position), ``distance_ratio`` (walked / commanded; null under 1 cm commanded),
  ``commanded_turn_deg`` and ``heading_error_deg`` (final yaw minus the path's, unwrapped),
  ``max_path_error_mm`` and ``final_path_error_mm`` (horizontal distance to the path's
  point of the same instant) and ``speed_error_rms_m_s`` (the trunk's mean velocity over
  each gait cycle against the path's, RMS over the cycles that fit in the run).
"""

from __future__ import annotations

import collections

import numpy as np

from scenarios.log import RunLog
from scenarios.oscillation import periodically_driven, steady_oscillation
from scenarios.schema import from_dict
from wbc.legged.gait_plan import GaitPlan
from wbc.legged.velocity import PlacedPath

STEADY_WINDOW_S = 2.0
"""Length of the steady-state window at the end of a run [s]."""
SETTLE_BAND_M = 0.005
"""Settling band of the Euclidean tool error [m]."""
SETTLE_HOLD_S = 1.0
"""A settle time counts only if the error then stays in the band this long [s]."""
SATURATION_LEVEL = 0.99
"""An effort at least this fraction of its limit is on the limit [-]."""
SATURATED_SHARE = 0.05
"""An actuator on its limit for at least this share of the steady window is reported [-]:
held against it, or hitting it on every cycle of an oscillation (a limit cycle)."""


def compute_metrics(log: RunLog) -> dict:
    """Metrics of ``log`` as a JSON-friendly dict (see the module docstring)."""
    t = log.t
    error = log.ee[:, log.axes_index] - log.r
    norm = np.linalg.norm(error, axis=1)
    duration = log.scenario["duration"]
    steady = t >= duration - STEADY_WINDOW_S
    t_end = log.scenario["command"]["t_end"]
    warnings = []
    if log.status != "ok" or (len(t) and t[-1] < duration - STEADY_WINDOW_S):
        steady = np.zeros_like(t, dtype=bool)  # stopped early: no steady window
    elif duration - STEADY_WINDOW_S < t_end:
        steady = np.zeros_like(t, dtype=bool)
        warnings.append(f"no steady-state error: the {STEADY_WINDOW_S:g} s window "
                        f"[{duration - STEADY_WINDOW_S:g}, {duration:g}] s starts before "
                        f"the command ends at {t_end:g} s (run at least "
                        f"{t_end + STEADY_WINDOW_S:g} s)")
    settle, settle_note = _settle_time(t, norm, t_end, duration)
    if settle_note and log.status == "ok":
        warnings.append(settle_note)
    tau_steady = log.tau[steady]
    out = {
        "status": log.status,
        "message": log.message,
        "rms_error_mm": 1e3 * float(np.sqrt(np.mean(norm**2))),
        "max_error_mm": 1e3 * float(np.max(norm)),
        "ss_error_mm": [1e3 * float(x) for x in np.mean(np.abs(error[steady]), axis=0)]
        if steady.any() else [float("nan")] * error.shape[1],
        "peak_effort": [float(x) for x in np.max(np.abs(log.tau), axis=0)],
        "settle_time_s": settle,
        "effort_std": [float(x) for x in np.std(tau_steady, axis=0)]
        if steady.any() else [float("nan")] * log.tau.shape[1],
        "final_time_s": float(t[-1]) if len(t) else 0.0,
        "warnings": warnings,
    }
    if log.qp_info:
        qp, failure_note = _qp_metrics(log.qp_info, t)
        out.update(qp)
        if failure_note:
            warnings.append(failure_note)
        mpc, mpc_note = _mpc_metrics(log.qp_info, t)
        out.update(mpc)
        if mpc_note:
            warnings.append(mpc_note)
    out["axes"] = log.axes
    out["ss_error_norm_mm"] = (1e3 * float(np.mean(norm[steady])) if steady.any()
                               else float("nan"))
    limit = np.asarray(log.meta.get("effort_limit", [np.inf] * log.tau.shape[1]), float)
    finite = np.isfinite(limit)
    out["peak_effort_ratio"] = (float(np.max(np.abs(log.tau[:, finite]) / limit[finite]))
                                if finite.any() and len(t) else 0.0)
    out["steady_saturation"], saturation_note = _steady_saturation(log, steady, limit)
    if saturation_note:
        warnings.append(saturation_note)
    cycle = None if not steady.any() or periodically_driven(log.scenario) else \
        steady_oscillation(t[steady], error[steady])
    out["steady_oscillation_mm"] = None if cycle is None else 1e3 * cycle.amplitude
    cycling = cycle is not None and cycle.sustained
    if cycling:
        warnings.append(
            f"the tool error oscillates by +-{1e3 * cycle.amplitude:.3g} mm at "
            f"{cycle.frequency:.3g} Hz along {log.axes[cycle.axis]} through the steady window "
            "without decaying (a limit cycle): the loop is at or past its stability margin "
            "(l1wbc check prints it)")
    if log.status == "ok" and (saturation_note or cycling):
        out["status"] = "ok, limit cycle" if cycling else "ok, on a limit"
    if "contact_force" in log.arrays:
        out.update(_contact_metrics(log))
        out.update(_force_jump(log))
        gait = log.scenario.get("gait", {})
        if gait.get("kind", "stand") != "stand" and len(t):
            out.update(path_metrics(log))
    return out


def _force_jump(log: RunLog) -> dict:
    """The largest one-tick change of a foot's commanded (whole-body QP) contact force."""
    if "qp_contact_force" not in log.arrays or len(log.t) < 2:
        return {}
    forces = log.arrays["qp_contact_force"][:len(log.t)]
    feet = log.in_contact.shape[1]
    if forces.shape[1] != 3 * feet:
        return {}
    forces = forces.reshape(len(forces), feet, 3)
    jumps = np.linalg.norm(np.diff(forces, axis=0), axis=2)
    weight = float(np.nanmean(forces[:, :, 2].sum(axis=1)))
    per_tick = np.where(np.isfinite(jumps), jumps, -np.inf).max(axis=1)  # (fallbacks: NaN)
    worst = int(np.argmax(per_tick))
    largest = float(per_tick[worst])
    if largest == -np.inf:
        return {}
    return {"max_force_jump_n": largest,
            "max_force_jump_ratio": largest / weight if weight > 0.0 else float("nan"),
            "max_force_jump_time_s": float(log.t[worst + 1])}


def commanded_path(log: RunLog) -> tuple[GaitPlan, np.ndarray, int]:
    """The gait of a walking log, its trunk path at each tick, placed where the logged
    trunk started (rows x, y [m], world heading [rad], vx, vy [m/s]), and the ticks of one
    gait cycle (0 when the log is shorter than two ticks)."""
    plan = from_dict(GaitPlan, log.scenario["gait"], "gait")
    trunk, t = log.trunk, log.t
    path = PlacedPath(plan.path, trunk[0, 0], trunk[0, 1], trunk[0, 5])
    points = [path.at(float(time)) for time in t]
    reference = np.array([[p.x, p.y, p.yaw, p.vx, p.vy] for p in points]).reshape(-1, 5)
    cycle = int(round(plan.period / float(t[1] - t[0]))) if len(t) > 1 else 0
    return plan, reference, cycle


def path_metrics(log: RunLog) -> dict:
    """The walking trunk against its commanded path (see the module docstring)."""
    plan, path, cycle = commanded_path(log)
    trunk, t = log.trunk, log.t
    reference = path[:, :2]
    planar = trunk[:, :2]
    steps = np.hypot(*np.diff(reference, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(steps)])  # the path's length up to each tick
    nearest = int(np.argmin(np.hypot(*(reference - planar[-1]).T)))
    commanded = float(along[-1])
    error = np.hypot(*(planar - reference).T)
    yaw = np.unwrap(trunk[:, 5])
    if 0 < cycle < len(t):  # the mean velocity over each gait cycle, measured and commanded
        measured = (planar[cycle:] - planar[:-cycle])
        commanded_shift = (reference[cycle:] - reference[:-cycle])
        speed_error = float(np.sqrt(np.mean(np.sum((measured - commanded_shift) ** 2, axis=1)))
                            / plan.period)
    else:
        speed_error = float("nan")
    return {
        "commanded_distance_m": commanded,
        "walked_distance_m": float(along[nearest]),
        "distance_ratio": float(along[nearest] / commanded) if commanded >= 0.01
        else float("nan"),
        "commanded_turn_deg": float(np.degrees(path[-1, 2] - trunk[0, 5])),
        "heading_error_deg": float(np.degrees(yaw[-1] - path[-1, 2])),
        "max_path_error_mm": 1e3 * float(error.max()),
        "final_path_error_mm": 1e3 * float(error[-1]),
        "speed_error_rms_m_s": speed_error,
    }


def _steady_saturation(log: RunLog, steady: np.ndarray, limit: np.ndarray
                       ) -> tuple[float | None, str]:
    """(the largest share of the steady window an actuator spends on its limit, a warning
    when it is at least SATURATED_SHARE, else "")."""
    finite = np.isfinite(limit) & (limit > 0.0)
    if not steady.any() or not finite.any():
        return None, ""
    on_limit = np.abs(log.tau[steady][:, finite]) >= SATURATION_LEVEL * limit[finite]
    share = on_limit.mean(axis=0)
    worst = int(np.argmax(share))
    if share[worst] < SATURATED_SHARE:
        return float(share[worst]), ""
    names = log.meta.get("actuators") or [f"actuator {i}" for i in range(len(limit))]
    name = np.asarray(names, dtype=object)[finite][worst]
    t = log.t[steady]
    return float(share[worst]), (
        f"{name} is on its effort limit ({limit[finite][worst]:g}) on "
        f"{100 * share[worst]:.0f} % of the steady window's ticks [{t[0]:.3g}, {t[-1]:.3g}] s "
        "(held against it, or hit on every cycle of an oscillation): the steady error is the "
        "limit's, not what the controller achieves; a lighter object, a start pose with less "
        "gravity load, a smaller command or lower gains would free it")


def _contact_metrics(log: RunLog) -> dict:
    force, stance = log.contact_force, log.in_contact
    mu = float(log.scenario["plant"]["friction"])
    if "contact_normal_force" in log.arrays:  # along the ground's normal
        normal = log.arrays["contact_normal_force"][:len(log.t)]
        tangential = np.sqrt(np.maximum(np.einsum("tni,tni->tn", force, force)
                                        - normal**2, 0.0))
    else:  # (a log from before terrain: flat ground)
        normal = force[:, :, 2]
        tangential = np.linalg.norm(force[:, :, :2], axis=2)
    violated = stance & (tangential > 1.01 * mu * normal + 1e-6)
    trunk, t = log.trunk, log.t
    if "trunk_reference" in log.arrays:  # shaped ground: the reference the run logged
        ref = np.asarray(log.arrays["trunk_reference"], float)[:len(t)]
        kept = np.isfinite(ref).all(axis=1)  # (a tick without a plan has none)
        trunk, ref = trunk[:len(ref)][kept], ref[kept]
        height_ref, roll_ref, pitch_ref = ref[:, 2], ref[:, 3], ref[:, 4]
    else:
        sway = log.scenario.get("trunk", {})
        w = 2.0 * np.pi * sway.get("frequency", 0.0)
        height_ref = trunk[0, 2] + sway.get("height_amplitude", 0.0) * np.sin(w * t)
        roll_ref = trunk[0, 3] + np.radians(sway.get("roll_amplitude_deg", 0.0)) \
            * np.sin(w * t)
        pitch_ref = trunk[0, 4] + np.radians(sway.get("pitch_amplitude_deg", 0.0)) \
            * np.sin(w * t)
    tilt = np.hypot(trunk[:, 3] - roll_ref, trunk[:, 4] - pitch_ref)
    ever = stance.any(axis=0)
    lost = ever & ~stance[-1] if len(t) else np.zeros(stance.shape[1], bool)
    return {
        "min_normal_force_n": float(np.min(np.where(stance, normal, np.inf))) if stance.any()
        else 0.0,
        "friction_violations": int(violated.any(axis=1).sum()),
        "max_slip_mm": 1e3 * float(np.max(log.slip[-1])) if len(t) else 0.0,
        "lift_offs": int(lost.sum()),
        "trunk_height_rms_mm": 1e3 * float(np.sqrt(np.mean((trunk[:, 2] - height_ref) ** 2))),
        "trunk_orientation_rms_deg": float(np.degrees(np.sqrt(np.mean(tilt**2)))),
        "stance_share": [float(x) for x in np.mean(stance, axis=0)] if len(t)
        else [0.0] * stance.shape[1],
    }


def _settle_time(t: np.ndarray, norm: np.ndarray, t_end: float, duration: float
                 ) -> tuple[float | None, str]:
    """(settle time after ``t_end`` [s] or None, a note when it cannot be trusted)."""
    after = t >= t_end
    if not after.any():
        return None, ""
    outside = np.nonzero((norm > SETTLE_BAND_M) & after)[0]
    if len(outside) == 0:
        return 0.0, ""
    last = outside[-1]
    if last == len(t) - 1:
        return None, ""
    entered = float(t[last + 1])
    if duration - entered < SETTLE_HOLD_S:
        return None, (f"no settle time: the error entered the {1e3 * SETTLE_BAND_M:g} mm band "
                      f"at t = {entered:.2f} s, less than {SETTLE_HOLD_S:g} s before the end")
    return entered - t_end, ""


def _mpc_metrics(info: list[dict], t: np.ndarray) -> tuple[dict, str]:
    """``qp_wbc``'s force MPC plans of a run (``mpc_plans``, ``mpc_failures``), and a
    warning when some failed (else ""); nothing without a force MPC."""
    arrived = [(k, i["mpc_plan"]) for k, i in enumerate(info) if "mpc_plan" in i]
    if not arrived:
        return {}, ""
    failed = [(k, status) for k, status in arrived if status != "ok"]
    note = ""
    if failed:
        k, status = failed[0]
        first = float(t[k]) if k < len(t) else float("nan")
        note = (f"the force MPC failed on {len(failed)} of {len(arrived)} plans (first "
                f"arriving at t = {first:.3f} s: {status}); the plan before it, or the "
                "least-norm force split when it had run out, served")
    return {"mpc_plans": len(arrived), "mpc_failures": len(failed)}, note


def _qp_metrics(info: list[dict], t: np.ndarray) -> tuple[dict, str]:
    """The QP metrics of a run, and a warning when some ticks fell back (else "")."""
    times = np.array([i.get("solve_time_s", np.nan) for i in info], float) * 1e6
    iters = np.array([i.get("iterations", 0) for i in info], float)
    failed = [k for k, i in enumerate(info) if i.get("fallback", False)]
    finite = times[np.isfinite(times)]
    note = ""
    if failed:
        first = float(t[failed[0]]) if failed[0] < len(t) else float("nan")
        note = (f"the QP failed on {len(failed)} of {len(info)} control ticks (first at "
                f"t = {first:.3f} s: {info[failed[0]].get('status', '?')}); those ticks "
                "applied the allocator's fallback efforts")
    return {
        "qp_failures": len(failed),
        "qp_solve_us": [float(np.median(finite)), float(np.percentile(finite, 99))]
        if len(finite) else [None, None],
        "qp_iterations": float(np.median(iters)) if len(iters) else None,
        "qp_paths": dict(sorted(collections.Counter(str(i.get("path", "qp")) for i in info)
                                .items())),
    }, note
