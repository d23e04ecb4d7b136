// What the compiled QP code shares: Eigen types, ProxQP's settings as the Python backend
// (wbc.qp.solvers.ProxsuiteSolver) sets them, and its status names.
//
// Used by the compiled qp_force (realized_force.hpp) and the whole-body seam
// (wbc/wholebody/native/tick.hpp), which sits above it.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>

#include <proxsuite/proxqp/dense/dense.hpp>

namespace l1wbc {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;  // column-major, owned by this library
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMap = Eigen::Map<RowMatrix>;
using ConstRowMap = Eigen::Map<const RowMatrix>;
using VectorMap = Eigen::Map<Vector>;
using ConstVectorMap = Eigen::Map<const Vector>;
using Index = Eigen::Index;

constexpr double kExactTol = 1e-9;  // wbc.qp.shortcuts.EXACT_TOL

// ProxQP's settings (those of wbc.qp.solvers.ProxsuiteSolver).
struct SolverSettings {
  double eps_abs = 1e-6, eps_rel = 0.0;
  int max_iter = 1000;
  bool check_duality_gap = true, warm_start = true;
  bool equality_initial_guess = false;  // else the previous result
  double eps_infeasible = 1e-9;  // ProxQP's eps_primal_inf and eps_dual_inf
};

// The path a tick took (wbc.qp.shortcuts.PATHS; none: it failed before any was tried).
enum class Path { reference = 0, equality = 1, qp = 2, none = 3 };

inline double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// ProxsuiteSolver._create's settings on a new ProxQP.
inline void configure(proxsuite::proxqp::dense::QP<double>& qp, const SolverSettings& s) {
  auto& st = qp.settings;
  st.eps_abs = s.eps_abs;
  st.eps_rel = s.eps_rel;
  st.max_iter = s.max_iter;
  st.eps_primal_inf = s.eps_infeasible;
  st.eps_dual_inf = s.eps_infeasible;
  st.check_duality_gap = s.check_duality_gap;
  if (s.check_duality_gap) {
    st.eps_duality_gap_abs = s.eps_abs;
    st.eps_duality_gap_rel = 0.0;
  }
  using proxsuite::proxqp::InitialGuessStatus;
  st.initial_guess = !s.warm_start ? InitialGuessStatus::NO_INITIAL_GUESS
                     : s.equality_initial_guess
                         ? InitialGuessStatus::EQUALITY_CONSTRAINED_INITIAL_GUESS
                         : InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
  st.verbose = false;
}

// wbc.qp.solvers.ProxsuiteSolver.solve's rule: a failed warm-started attempt is retried
// once cold (a failed attempt resets the solver), the two attempts' iterations summed.
// `attempt()` solves once, writes `iterations` and returns whether it succeeded. Returns
// whether it retried.
template <typename Attempt>
bool retry_cold_once(Attempt attempt, bool warm, int& cold_retries, int& iterations) {
  if (attempt() || !warm) return false;
  ++cold_retries;
  const int first = iterations;
  attempt();
  iterations += std::max(first, 0);
  return true;
}

// The name proxsuite's Python binding gives a status (QPSolverOutput.name).
inline const char* status_name(proxsuite::proxqp::QPSolverOutput status) {
  using proxsuite::proxqp::QPSolverOutput;
  switch (status) {
    case QPSolverOutput::PROXQP_SOLVED: return "PROXQP_SOLVED";
    case QPSolverOutput::PROXQP_MAX_ITER_REACHED: return "PROXQP_MAX_ITER_REACHED";
    case QPSolverOutput::PROXQP_PRIMAL_INFEASIBLE: return "PROXQP_PRIMAL_INFEASIBLE";
    case QPSolverOutput::PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE:
      return "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE";
    case QPSolverOutput::PROXQP_DUAL_INFEASIBLE: return "PROXQP_DUAL_INFEASIBLE";
    case QPSolverOutput::PROXQP_NOT_RUN: return "PROXQP_NOT_RUN";
  }
  return "PROXQP_UNKNOWN";
}

}  // namespace l1wbc
