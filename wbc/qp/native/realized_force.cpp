// qp_force compiled (see realized_force.hpp): the numbers of QPForceAllocator's Python
// tick, step by step.
#include "realized_force.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace l1wbc {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// DenseQP.max_violation of a box-only QP: the largest excess over a bound, at least 0.
double box_violation(const Vector& x, const Vector& lb, const Vector& ub) {
  double worst = 0.0;
  for (Index i = 0; i < x.size(); ++i)
    worst = std::max(worst, std::max(lb[i] - x[i], x[i] - ub[i]));
  return worst;
}

}  // namespace

RealizedForce::RealizedForce(ForceStructure structure, SolverSettings settings)
    : s_(std::move(structure)), settings_(settings) {
  const Index na = s_.selection.rows();
  if (s_.limit.size() != na || s_.saturation_level.size() != na)
    throw std::invalid_argument("RealizedForce: limit and saturation_level need na entries");
  H_.resize(na, na);
  g_.resize(na);
  ub_ = s_.limit;
  lb_ = -s_.limit;
  weight2_ = 2.0 * s_.weight;
}

void RealizedForce::fail(ForceSolution& out, const std::string& reason) const {
  out.success = false;
  out.status = reason;
  out.objective = kNaN;
}

void RealizedForce::solve(const ConstRowMap& J, const ConstVectorMap& F, const ConstVectorMap& q,
                          const ConstVectorMap& v, const double* tau_null,
                          const double* force_map, bool shortcuts, ForceSolution& out) {
  const Index na = s_.selection.rows(), nv = s_.selection.cols(), k = J.rows();
  out.iterations = -1;
  out.solve_time_s = out.prepare_time_s = out.build_time_s = 0.0;
  out.path = Path::none;  // until a path is tried (the Python tick's "none")
  out.saturated = false;
  out.x.setConstant(na, kNaN);  // (no stale solution on a tick that fails first)
  // QPAllocator.allocate: one number, as NaN and inf propagate into it
  if (!std::isfinite(F.dot(F) + q.dot(q) + v.dot(v) + J.sum()))
    return fail(out, "non-finite input");
  // QPForceAllocator.prepare: tau_jt = S J^T F (+ the null-space posture's efforts)
  const auto start = std::chrono::steady_clock::now();
  generalized_.noalias() = J.transpose() * F;
  if (s_.full_actuation) tau_jt_ = generalized_;
  else tau_jt_.noalias() = s_.selection * generalized_;
  if (tau_null) tau_jt_ += ConstVectorMap(tau_null, na);
  out.prepare_time_s = seconds_since(start);
  // RealizedForceQP.build: P, then H, g and the constant
  const auto build = std::chrono::steady_clock::now();
  if (force_map) {
    p_map_ = ConstRowMap(force_map, k, nv);
  } else {
    gram_.noalias() = J * J.transpose();
    gram_llt_.compute(gram_);
    if (gram_llt_.info() != Eigen::Success) {
      out.build_time_s = seconds_since(build);
      return fail(out, "exception: LinAlgError: J J^T of the task is not positive definite "
                       "(Eigen LLT): the task Jacobian has lost rank");
    }
    p_map_ = J;
    gram_llt_.solveInPlace(p_map_);
  }
  if (s_.full_actuation) a_mat_ = p_map_;
  else a_mat_.noalias() = p_map_ * s_.selection.transpose();
  b_vec_.noalias() = p_map_ * generalized_;
  weighted_.noalias() = weight2_.asDiagonal() * a_mat_;  // 2 W A
  const double r = s_.regularization;
  H_.noalias() = a_mat_.transpose() * weighted_;
  H_.diagonal().array() += 2.0 * r;
  g_.noalias() = -(weighted_.transpose() * b_vec_);
  g_ -= 2.0 * r * tau_jt_;
  constant_ = 0.5 * b_vec_.dot(weight2_.cwiseProduct(b_vec_)) + r * tau_jt_.dot(tau_jt_);
  out.build_time_s = seconds_since(build);
  if (!std::isfinite(H_.sum() + g_.sum())) return fail(out, "non-finite QP data");
  // the exact shortcut: with no equality, the unconstrained optimum; inside the box it is
  // the optimum (wbc.qp.shortcuts, path "equality")
  const auto solve_start = std::chrono::steady_clock::now();
  bool solved = false;
  if (shortcuts) {
    h_ldlt_.compute(H_);
    // dsysv reports an exact zero pivot as singular (the Python shortcut then declines)
    if (h_ldlt_.info() == Eigen::Success && (h_ldlt_.vectorD().array() != 0.0).all()) {
      out.x = -g_;
      h_ldlt_.solveInPlace(out.x);
      if (std::isfinite(out.x.sum()) && box_violation(out.x, lb_, ub_) <= kExactTol) {
        out.success = true;
        out.status = "equality";
        out.iterations = 0;
        out.objective = 0.5 * out.x.dot(H_ * out.x) + g_.dot(out.x) + constant_;
        out.path = Path::equality;
        out.solve_time_s = seconds_since(solve_start);
        solved = true;
      }
    }
  }
  if (!solved) {
    out.path = Path::qp;
    const bool warm = settings_.warm_start && solver_ != nullptr;
    retry_cold_once([&] { return proxqp_attempt(out); }, warm, cold_retries, out.iterations);
    out.solve_time_s = seconds_since(solve_start);
    if (!out.success) return;  // the status is the reason
    const double violation = box_violation(out.x, lb_, ub_);
    if (violation > s_.feasibility_tol) {
      solver_.reset();
      char text[64];
      std::snprintf(text, sizeof text, " but violation %.2e", violation);
      return fail(out, out.status + text);
    }
  }
  out.tau = out.x.cwiseMax(lb_).cwiseMin(ub_);
  out.saturated = (out.tau.cwiseAbs().array() >= s_.saturation_level.array()).any();
  if (s_.full_actuation) out.applied.noalias() = p_map_ * out.tau;
  else out.applied.noalias() = p_map_ * (s_.selection.transpose() * out.tau);
}

bool RealizedForce::proxqp_attempt(ForceSolution& out) {
  using proxsuite::nullopt;
  const Index n = H_.rows();
  try {
    if (!solver_) {
      solver_ = std::make_unique<proxsuite::proxqp::dense::QP<double>>(n, 0, 0, true);
      configure(*solver_, settings_);
      ++initializations;
      solver_->init(H_, g_, nullopt, nullopt, nullopt, nullopt, nullopt, lb_, ub_);
    } else {
      solver_->update(H_, g_, nullopt, nullopt, nullopt, nullopt, nullopt, lb_, ub_);
    }
    solver_->solve();
  } catch (const std::exception& exc) {
    solver_.reset();
    out.x = Vector::Constant(n, kNaN);
    out.iterations = -1;
    fail(out, std::string("exception: ") + exc.what());
    return false;
  }
  const auto& results = solver_->results;
  out.x = results.x;
  const bool finite = std::isfinite(out.x.sum());
  const auto status = results.info.status;
  out.success = finite && status == proxsuite::proxqp::QPSolverOutput::PROXQP_SOLVED;
  out.status = status_name(status);
  out.iterations = static_cast<int>(results.info.iter);
  out.objective = finite ? results.info.objValue + constant_ : kNaN;
  if (!out.success) solver_.reset();  // never warm start from a failed result
  return out.success;
}

}  // namespace l1wbc
