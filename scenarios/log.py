"""The time series of one controller's run, and its npz file format.

Every array has one row per control step (time t_k = k dt, before the step's
plant integration). Arrays, with units (world frame; the k task axes are named in
``meta["axes"]``, the na actuators in ``meta["actuators"]``):

    t          (N,)       time [s]
    q, v       (N, nq), (N, nv)  generalized position / velocity of the plant
                          [m, rad, quaternion; m/s, rad/s]
    X          (N, 2k)    true task state [p_1, v_1, p_2, v_2, ...] [m, m/s]
    X_measured (N, 2k)    what the controller saw (with noise) [m, m/s]
    r          (N, k)     commanded tool position [m]
    r_pd       (N, 2k)    commanded [r_1, rdot_1, ...] [m, m/s]
    u          (N, k)     commanded task force [N]
    u_applied  (N, k)     task force that the efforts reaching the plant realize [N]
    tau        (N, na)    actuated efforts sent to the plant (after any actuator delay;
                          the plant saturates them at meta["effort_limit"]) [N, N m]
    sigma      (N, ns)    adaptive estimates [sigma1; sigma2] (ns = 0 without L1)
    push       (N, 3)     external force on the base [N]
    ee         (N, 3)     tool position in 3-D [m]

Runs with a QP allocator add, per tick: ``qp_solve_us`` (N,) [us], ``qp_iterations`` (N,)
and ``qp_fallback`` (N,) (True where the QP failed and the safe command was applied).

Robots with ground contacts (nc contact frames, named in ``meta["contacts"]``) add:

    contact_force (N, nc, 3)  contact force on each foot, world frame [N]
    contact_normal_force (N, nc)  its part along the ground's normal [N] (logs written
                              before terrain had none: the world z part is that on flat
                              ground)
    in_contact    (N, nc)     whether each foot touches the ground
    slip          (N, nc)     cumulative tangential slip of each foot [m]
    trunk         (N, 6)      trunk pose [x, y, z (m), roll, pitch, yaw (rad)]
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ARRAYS = ("t", "q", "v", "X", "X_measured", "r", "r_pd", "u", "u_applied", "tau", "sigma",
          "push", "ee")
CONTACT_ARRAYS = ("contact_force", "in_contact", "slip", "trunk")


@dataclass
class RunLog:
    """One controller's rollout on one scenario.

    Attributes:
        controller: controller name (``pd``, ``l1``, ``l1pd``, ``l1pd_ff``).
        scenario: the fully resolved scenario (a plain dict, as loaded and validated).
        arrays: the named arrays of the module docstring.
        status: ``"ok"``, ``"diverged"``, ``"fell"`` or ``"error"`` (the controller or a
            plug-in raised).
        message: why a run stopped early (empty when it did not).
        qp_info: per-step allocator diagnostics (status, iterations, solve_time_s, ...).
        meta: names and limits: ``axes`` (task axis names), ``robot``, ``actuators``,
            ``effort_limit`` [N, N m], ``contacts``.
    """

    controller: str
    scenario: dict
    arrays: dict[str, np.ndarray]
    status: str = "ok"
    message: str = ""
    qp_info: list[dict] = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    @property
    def axes(self) -> list[str]:
        """Names of the task axes (``["x", "z"]`` for the paper's robot)."""
        return list(self.meta.get("axes") or (["x", "z"] if self.r.shape[1] == 2
                                              else ["x", "y", "z"][:self.r.shape[1]]))

    @property
    def axes_index(self) -> list[int]:
        """World indices (0 = x, 1 = y, 2 = z) of the task axes."""
        return ["xyz".index(a) for a in self.axes]

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    def save(self, path: str | Path) -> Path:
        """Write ``<path>`` as an npz with the arrays plus a JSON ``meta`` entry."""
        path = Path(path)
        meta = {"controller": self.controller, "scenario": self.scenario,
                "status": self.status, "message": self.message, "meta": self.meta}
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **self.arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> RunLog:
        """Read a file written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {name: data[name] for name in data.files if name != "meta"}
        return cls(controller=meta["controller"], scenario=meta["scenario"], arrays=arrays,
                   status=meta["status"], message=meta["message"], meta=meta.get("meta", {}))
