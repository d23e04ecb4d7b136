// qp_wbc's allocate compiled: from the measured state, the tool's force, the kinematics pass
// and the legged plan's per-tick part to the clipped efforts, in one call.
//
// What the Python allocator does on a tick (wbc/wholebody/allocator.py's prepare, the seam,
// the checks and the clip), in the same order and with the same formulas:
//   M, h                 the controller model's CRBA and nonlinear effects (DynamicsPass)
//   a_post               posture PD: kp difference(q, q_nominal) - kd v, its free-flyer rows
//                        the plan's trunk acceleration, or (standing) the trunk PD of a
//                        still reference (trunk_pd.hpp)
//   joint bounds         2 (q_min - q - v T) / T^2 and 2 (q_max - q - v T) / T^2
//   the seam             Tick::solve (tick.hpp): references, shortcuts, the QP
//   checks               a QP solution beyond the feasibility tolerance is a failure
//   efforts              clip(tau, -limit, limit)
//   the trunk loop       the accelerations (z, roll, pitch) the solution realizes, for its
//                        predictor (trunk_pd.hpp's trunk_acceleration)
// A tick it cannot finish (a failed solve, a violation, a singular system) is left to the
// Python side, which owns the fallback.
#pragma once

#include <memory>
#include <vector>

#include "tick.hpp"
#include "../../../robots/native/dynamics_pass.hpp"

namespace l1wbc {

// What stays fixed over a run (read from the Python allocator after its first tick).
struct AllocateSpec {
  Vector q_nominal;              // (nq,) the start configuration the posture PD holds
  double posture_kp = 0.0, posture_kd = 0.0;
  bool trunk = false;            // a floating base: the trunk rows are the trunk PD's
  double trunk_kp = 0.0, trunk_kd = 0.0;
  double trunk_path[9] = {};     // the still reference's planar path (TrunkTracker._held)
  double start_translation[3] = {};
  double start_rotation[9] = {};  // row-major
  std::vector<int> bound_q, bound_v;  // each bounded joint's entry of q and of v
  Vector q_min, q_max;           // (nb,) [m, rad], inf: none
  double horizon = 0.05, horizon_squared = 0.0025;  // T [s], T^2 as Python computes it
  Vector effort_limit;           // (na,)
  Vector saturation_level;       // (na,) |tau| from which an effort counts as saturated
  double feasibility_tol = 1e-4;
  int contact_row = 0;           // the contacts' first row in the kinematics pass's stack
  bool trunk_realized = false;   // also the trunk accelerations the solution realizes
};

// The legged plan's per-tick part (wbc.legged.plan.LeggedPlan); nullptr: every foot down,
// no swing target, the trunk PD of the still reference, no planned forces, no caps.
struct TickPlan {
  const bool* stance = nullptr;               // (nc,)
  const double* swing_target = nullptr;       // (nc, 3) row-major, NaN where none
  const double* trunk_acceleration = nullptr;  // (6,) base frame
  const double* force_plan = nullptr;         // (nf,) [N]
  const double* force_upper = nullptr;        // (nf,) [N]
};

// One tick's results beyond the seam's Solution.
struct AllocateOut {
  Vector mass_matrix_rows, nonlinear_effects, posture_acceleration, joint_lower, joint_upper;
  Vector tau_clipped;
  Vector trunk_realized;        // (3 or 0) [(R (a_lin + omega x v_lin))_z, a_ang_x, a_ang_y]
  bool finite_input = true;     // false: nothing was computed (the Python side falls back)
  bool ok = false;              // false: the Python side redoes or falls back
  bool saturated = false;       // an effort at its saturation level
  double violation = 0.0;       // a QP path's max violation (0 otherwise)
  double prepare_time_s = 0.0;  // M, h, a_post and the bounds
};

class AllocateStep {
 public:
  AllocateStep(Tick& tick, DynamicsPass& pass, AllocateSpec spec);

  // q (nq), v (nv), F (k), J (k, nv) row-major, Jb (k); the kinematics pass's stacked
  // frame Jacobians (rows, nv) row-major and biases (rows), the contacts' rows from
  // spec().contact_row on.
  void step(const double* q, const double* v, const double* F, const double* J,
            const double* Jb, const double* frame_jacobians, const double* frame_biases,
            int k, const TickPlan& plan, bool shortcuts, Solution& solution,
            AllocateOut& out);

  const AllocateSpec& spec() const { return spec_; }

 private:
  Tick& tick_;
  DynamicsPass& pass_;
  AllocateSpec spec_;
  RowMatrix mass_;  // (nv, nv)
  std::unique_ptr<bool[]> stance_;
  RowMatrix swing_;  // (nc, 3) NaN: no swing
  Vector dq_;
};

}  // namespace l1wbc
