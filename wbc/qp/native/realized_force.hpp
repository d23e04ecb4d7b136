// qp_force compiled: the allocator's tick of wbc.qp.fixed_base.QPForceAllocator (the
// problem of wbc/qp/realized_force.py) from the task's Jacobian and force to the efforts.
//
//   min_tau ||A tau - b||^2_W + r ||tau - tau_jt||^2   s.t.  -limit <= tau <= limit
//   A = P S^T, b = P J^T F, tau_jt = S J^T F (+ tau_null), P = (J J^T)^-1 J or given
//
// The same steps as the Python reference: the checks of QPAllocator.allocate, the
// formulas of RealizedForceQP.build, the exact shortcut of wbc.qp.shortcuts (the
// unconstrained optimum, accepted when it is inside the box) and ProxQP with the Python
// backend's settings and warm start, then the clipped efforts and the force they realize.
#pragma once

#include <memory>
#include <string>

#include "proxqp.hpp"

namespace l1wbc {

// What stays fixed over a run (QPForceAllocator.reset).
struct ForceStructure {
  Matrix selection;          // S (na, nv)
  bool full_actuation = true;
  Vector limit;              // (na,) [N or N m], inf: unlimited
  Vector saturation_level;   // (na,) |tau| at or above it counts as saturated
  double regularization = 1e-4;  // r [1/(N m)^2]
  Vector weight;             // W (k,) [1/N^2]
  double feasibility_tol = 1e-4;
};

// One tick's result; on failure (success false) the caller applies its safe command.
struct ForceSolution {
  Vector x;        // the QP's solution (na,)
  Vector tau;      // x clipped to the limits (na,)
  Vector applied;  // P S^T tau, the task force the efforts realize (k,)
  bool success = false, saturated = false;
  std::string status;  // "equality", ProxQP's status, or the failure's reason
  int iterations = 0;
  double prepare_time_s = 0.0, build_time_s = 0.0, solve_time_s = 0.0, objective = 0.0;
  Path path = Path::qp;
};

class RealizedForce {
 public:
  RealizedForce(ForceStructure structure, SolverSettings settings);

  // One tick: J (k, nv), F (k,), q, v (only checked finite), tau_null (na,) or nullptr,
  // force_map (k, nv) or nullptr for the static (J J^T)^-1 J.
  void solve(const ConstRowMap& J, const ConstVectorMap& F, const ConstVectorMap& q,
             const ConstVectorMap& v, const double* tau_null, const double* force_map,
             bool shortcuts, ForceSolution& out);
  void reset() { solver_.reset(); }  // the next QP solve starts with ProxQP's init

  int initializations = 0;  // how many times the persistent QP was (re)built
  int cold_retries = 0;     // failed warm starts retried from scratch

 private:
  bool proxqp_attempt(ForceSolution& out);
  void fail(ForceSolution& out, const std::string& reason) const;

  ForceStructure s_;
  SolverSettings settings_;
  Matrix H_;
  Vector g_, lb_, ub_;
  // per-tick work arrays, sized once (no allocation on a tick with a fixed-size task)
  Matrix gram_, p_map_, a_mat_, weighted_;
  Vector generalized_, tau_jt_, b_vec_, weight2_;
  Eigen::LLT<Matrix> gram_llt_;
  Eigen::LDLT<Matrix> h_ldlt_;
  double constant_ = 0.0;
  std::unique_ptr<proxsuite::proxqp::dense::QP<double>> solver_;
};

}  // namespace l1wbc
