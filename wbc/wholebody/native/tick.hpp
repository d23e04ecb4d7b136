// The whole-body tick's seam compiled: one bundle of arrays in, the solution out.
//
// The same three steps as the Python reference (wbc/wholebody/tick.py, whose module
// docstring defines them): the tool's acceleration a_des, the consistent reference
// x_ref = (a_ref, f_ref) and tau_ref, then x_ref when the tick's arrays prove it optimal,
// else the QP written out for this one problem, solved by the equality-constrained KKT
// solve when that meets every inequality, else by ProxQP (its C++ API, header-only).
// Plain float64 data, world axes; matrices from Python are row-major (numpy's order).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "../../qp/native/proxqp.hpp"

namespace l1wbc {

// What stays fixed over a run (the fields of wbc.wholebody.arrays.TickStructure).
struct Structure {
  int nv = 0, na = 0;
  std::vector<int> manipulator;         // entries of v that carry the tool
  std::vector<int> force_dims;          // each contact's force entries (3, 6 or 12)
  std::vector<int> motion_dims;         // each contact's motion rows (its force entries; 6 a sole)
  std::vector<Matrix> cones;            // each contact's cone rows (rows, d)
  Vector stance_lower, stance_upper;    // (nf,) [N, N m]
  Vector force_weight;                  // (nf,)
  Vector tool_weight;                   // (k,)
  Vector trunk_weight;                  // (6,) on a floating base, else (0,)
  Vector posture_weight;                // (na,)
  Vector effort_weight;                 // (na,)
  Vector swing_weight;                  // (3,) or (0,) without swing tasks
  Vector projection_inverse_weight;     // (nv,)
  Vector effort_limit;                  // (na,) [N m], inf: unlimited
  std::vector<int> joint_bounds;        // entries of a with acceleration bounds
  bool floating_base = false;

  int nf() const;
  int nm() const;
  int n() const { return nv + nf(); }
  int n_eq() const { return nv - na + nm(); }
  int n_in() const;
};

// One tick's inputs (wbc.wholebody.arrays.TickArrays), as views of the caller's arrays.
struct Arrays {
  ConstRowMap mass_matrix;         // (nv, nv)
  ConstVectorMap nonlinear_effects;
  ConstVectorMap tool_force;       // (k,)
  ConstRowMap tool_jacobian;       // (k, nv)
  ConstVectorMap tool_bias;        // (k,)
  ConstRowMap contact_jacobian;    // (nf, nv)
  ConstVectorMap contact_bias;     // (nf,)
  const bool* stance;              // (nc,)
  ConstRowMap swing_target;        // (nc, 3), NaN where none
  ConstVectorMap posture_acceleration;
  const double* force_plan;        // (nf,) or nullptr
  ConstVectorMap joint_lower, joint_upper;
  const double* force_upper = nullptr;  // (nf,) this tick's caps on the forces, or nullptr
  ConstRowMap motion_jacobian;     // (nm, nv): the rows a stance contact holds still
  ConstVectorMap motion_bias;      // (nm,) (contact_jacobian and contact_bias for point feet)
};

// The buffers of the caller's DenseQP (wbc.qp.problem.DenseQP), written in place.
struct QPBuffers {
  RowMap H; VectorMap g; RowMap A; VectorMap b; RowMap C;
  VectorMap l, u, lb, ub;
};

// Per stance pattern: the rows, weights and bounds it selects (tick.StancePattern).
struct Pattern {
  std::vector<int> stance_rows, swing_rows, swing_contacts, rows;
  Vector row_weights, force_lower, force_upper;
  Matrix stance_cone;               // (rows, nf)
  bool all_stance = true;
  Vector carried;                   // 1 stance entry, 0 swing entry (nf,)
};

// Everything a tick returns to Python (the fields of tick.TickSolution).
struct Solution {
  Vector a_des; Matrix inverse_lambda; Vector drift;
  Vector a_ref, f_ref, tau_ref, x_ref;
  Matrix rows; Vector rhs, row_weights; Matrix dynamics;
  Vector x, tau;
  // the F whose paper mapping gives the tool acceleration of x (NaN where x is not finite
  // or J_m M_mm^-1 J_m^T is not positive definite: the Python side then decides)
  Vector applied_force;
  bool success = false;
  std::string status;
  int iterations = 0;
  double solve_time_s = 0.0, assembly_time_s = 0.0, objective = 0.0;
  Path path = Path::qp;
};

class Tick {
 public:
  Tick(Structure structure, SolverSettings settings, QPBuffers qp);

  // Steps 1-3; throws std::runtime_error where the Python reference raises.
  void solve(const Arrays& t, bool shortcuts, Solution& out);
  // Forget the warm start (the next QP solve starts with ProxQP's init).
  void reset() { solver_.reset(); }

  const Structure& structure() const { return s_; }
  // The largest violation of the QP the latest solve wrote (wbc.qp.problem.DenseQP's).
  double max_violation(const Vector& x) const;
  int initializations = 0;  // how many times the persistent QP was (re)built
  int cold_retries = 0;     // failed warm starts retried from scratch

 private:
  const Pattern& pattern(const Arrays& t);
  void tool_acceleration(const Arrays& t, Solution& out);
  void consistent_reference(const Arrays& t, const Pattern& p, Solution& out);
  std::optional<double> reference_objective(const Arrays& t, const Pattern& p,
                                            const Solution& out) const;
  void assemble(const Arrays& t, const Pattern& p, const Solution& out);
  bool equality_optimum(Vector& x) const;
  double objective(const Vector& x) const;
  bool qp_is_finite() const;
  void proxqp_solve(Solution& out);
  bool proxqp_attempt(Solution& out);

  Structure s_;
  SolverSettings settings_;
  QPBuffers qp_;
  double constant_ = 0.0;
  std::vector<int> force_starts_, motion_starts_;
  Vector diagonal_;     // the trunk, posture and force tasks' diagonal (n,)
  Matrix cone_rows_;    // every contact's cone rows on x (rows, n)
  Vector force_lower_, force_upper_;  // this tick's force bounds: the pattern's, capped
  std::map<std::uint64_t, Pattern> patterns_;
  std::unique_ptr<proxsuite::proxqp::dense::QP<double>> solver_;
};

}  // namespace l1wbc
