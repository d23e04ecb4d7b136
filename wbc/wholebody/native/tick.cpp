// The compiled seam (see tick.hpp): the numbers of wbc/wholebody/tick.py, step by step.
#include "tick.hpp"

#include <Eigen/src/Core/ConditionEstimator.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace l1wbc {
namespace {

constexpr double kStationaryTol = 1e-9;  // wbc.qp.shortcuts.STATIONARY_TOL
constexpr double kNormalEquationsRcond = 1e-6;  // robots.linalg.NORMAL_EQUATIONS_RCOND
constexpr double kInf = std::numeric_limits<double>::infinity();

// x with a x = b for a symmetric a: Cholesky, else LU (robots.linalg.spd_solve).
template <typename Rhs>
Matrix spd_solve(const Matrix& a, const Rhs& b) {
  Eigen::LLT<Matrix> llt(a);
  if (llt.info() == Eigen::Success) return llt.solve(b);
  Eigen::FullPivLU<Matrix> lu(a);
  if (!lu.isInvertible()) throw std::runtime_error("Singular matrix");
  return lu.solve(b);
}

// The least-norm least-squares x of a x = b (robots.linalg.least_squares).
Vector least_squares(const Matrix& a, const Vector& b) {
  const Index m = a.rows(), n = a.cols();
  if (m <= n) {
    Matrix gram = a * a.transpose();
    Eigen::LLT<Matrix> llt(gram);
    if (llt.info() == Eigen::Success) {
      const double rcond = Eigen::internal::rcond_estimate_helper(gram.trace(), llt);
      if (rcond >= kNormalEquationsRcond) return a.transpose() * llt.solve(b);
    }
  }
  Eigen::JacobiSVD<Matrix> svd(a, Eigen::ComputeThinU | Eigen::ComputeThinV);
  svd.setThreshold(std::numeric_limits<double>::epsilon() * static_cast<double>(std::max(m, n)));
  return svd.solve(b);
}

double max_abs(const Vector& v) { return v.size() ? v.cwiseAbs().maxCoeff() : 0.0; }

}  // namespace

int Structure::nf() const {
  int total = 0;
  for (int d : force_dims) total += d;
  return total;
}

int Structure::nm() const {
  int total = 0;
  for (int d : motion_dims) total += d;
  return total;
}

int Structure::n_in() const {
  int rows = na;
  for (const Matrix& cone : cones) rows += static_cast<int>(cone.rows());
  return rows;
}

Tick::Tick(Structure structure, SolverSettings settings, QPBuffers qp)
    : s_(std::move(structure)), settings_(settings), qp_(qp) {
  if (s_.force_dims.size() > 32) throw std::invalid_argument("at most 32 contacts");
  if (s_.motion_dims.size() != s_.force_dims.size())
    throw std::invalid_argument("one motion dimension per contact");
  const int n = s_.n(), nv = s_.nv;
  int start = 0;
  for (int d : s_.force_dims) { force_starts_.push_back(start); start += d; }
  start = 0;
  for (int d : s_.motion_dims) { motion_starts_.push_back(start); start += d; }
  diagonal_ = Vector::Zero(n);
  diagonal_.segment(nv - s_.na, s_.na) = s_.posture_weight;
  if (s_.floating_base) diagonal_.head(6) = s_.trunk_weight;
  diagonal_.tail(s_.nf()) = s_.force_weight;
  cone_rows_ = Matrix::Zero(s_.n_in() - s_.na, n);
  Index row = 0;
  for (size_t i = 0; i < s_.cones.size(); ++i) {
    const Matrix& cone = s_.cones[i];
    cone_rows_.block(row, nv + force_starts_[i], cone.rows(), cone.cols()) = cone;
    row += cone.rows();
  }
}

const Pattern& Tick::pattern(const Arrays& t) {
  const size_t nc = s_.force_dims.size();
  const bool swing_tasks = s_.swing_weight.size() > 0;
  std::uint64_t key = 0;
  for (size_t i = 0; i < nc; ++i) {
    if (t.stance[i]) key |= std::uint64_t{1} << i;
    else if (swing_tasks && !std::isnan(t.swing_target(static_cast<Index>(i), 0)))
      key |= std::uint64_t{1} << (32 + i);
  }
  auto found = patterns_.find(key);
  if (found != patterns_.end()) return found->second;
  Pattern p;
  const int nf = s_.nf();
  p.force_lower = Vector::Zero(nf);
  p.force_upper = Vector::Zero(nf);
  p.carried = Vector::Zero(nf);
  int cone_count = 0;
  for (size_t i = 0; i < nc; ++i) if (t.stance[i]) cone_count += s_.cones[i].rows();
  p.stance_cone = Matrix::Zero(cone_count, nf);
  Index cone_row = 0;
  for (size_t i = 0; i < nc; ++i) {
    const int start = force_starts_[i], d = s_.force_dims[i];
    const int row = motion_starts_[i], rows = s_.motion_dims[i];
    if (t.stance[i]) {
      for (int r = row; r < row + rows; ++r) p.stance_rows.push_back(r);
      p.force_lower.segment(start, d) = s_.stance_lower.segment(start, d);
      p.force_upper.segment(start, d) = s_.stance_upper.segment(start, d);
      p.stance_cone.block(cone_row, start, s_.cones[i].rows(), d) = s_.cones[i];
      cone_row += s_.cones[i].rows();
      p.carried.segment(start, d).setOnes();
    } else {
      p.all_stance = false;
      if (key >> (32 + i) & 1) {
        for (int r = row; r < row + 3; ++r) p.swing_rows.push_back(r);
        p.swing_contacts.push_back(static_cast<int>(i));
      }
    }
  }
  p.rows = p.stance_rows;
  p.rows.insert(p.rows.end(), p.swing_rows.begin(), p.swing_rows.end());
  const Index k = s_.tool_weight.size(), n_swing = p.swing_contacts.size();
  p.row_weights = Vector::Zero(p.stance_rows.size() + 3 * n_swing + k);
  Index at = p.stance_rows.size();
  for (Index c = 0; c < n_swing; ++c, at += 3) p.row_weights.segment(at, 3) = s_.swing_weight;
  p.row_weights.tail(k) = s_.tool_weight;
  return patterns_.emplace(key, std::move(p)).first->second;
}

void Tick::tool_acceleration(const Arrays& t, Solution& out) {
  const auto& cols = s_.manipulator;
  const Index nm = cols.size(), k = t.tool_jacobian.rows();
  Matrix j_m(k, nm), m_mm(nm, nm), rhs(nm, k + 1);
  for (Index c = 0; c < nm; ++c) {
    j_m.col(c) = t.tool_jacobian.col(cols[c]);
    for (Index r = 0; r < nm; ++r) m_mm(r, c) = t.mass_matrix(cols[r], cols[c]);
    rhs(c, k) = t.nonlinear_effects[cols[c]];
  }
  rhs.leftCols(k) = j_m.transpose();
  const Matrix minv = spd_solve(m_mm, rhs);
  out.inverse_lambda = j_m * minv.leftCols(k);
  out.drift = j_m * minv.col(k);
  out.a_des = out.inverse_lambda * t.tool_force - out.drift + t.tool_bias;
}

void Tick::consistent_reference(const Arrays& t, const Pattern& p, Solution& out) {
  const int nv = s_.nv, nf = s_.nf();
  const Index k = t.tool_jacobian.rows(), m = p.rows.size() + k;
  out.rows.resize(m, nv);
  out.rhs.resize(m);
  Index r = 0;
  for (int row : p.stance_rows) {
    out.rows.row(r) = t.motion_jacobian.row(row);
    out.rhs[r++] = -t.motion_bias[row];
  }
  for (size_t c = 0; c < p.swing_contacts.size(); ++c) {
    for (int j = 0; j < 3; ++j, ++r) {
      const int row = p.swing_rows[3 * c + j];
      out.rows.row(r) = t.motion_jacobian.row(row);
      out.rhs[r] = t.swing_target(p.swing_contacts[c], j) - t.motion_bias[row];
    }
  }
  out.rows.bottomRows(k) = t.tool_jacobian;
  out.rhs.tail(k) = out.a_des - t.tool_bias;
  out.row_weights = p.row_weights;
  const Matrix winv_at = s_.projection_inverse_weight.asDiagonal() * out.rows.transpose();
  const Vector a_post = t.posture_acceleration;
  const Matrix gram = out.rows * winv_at;
  out.a_ref = a_post + winv_at * spd_solve(gram, out.rhs - out.rows * a_post);
  out.dynamics.resize(nv, nv + nf);
  out.dynamics.leftCols(nv) = t.mass_matrix;
  out.dynamics.rightCols(nf) = -t.contact_jacobian.transpose();
  if (t.force_plan != nullptr) {
    out.f_ref = ConstVectorMap(t.force_plan, nf);
  } else if (!s_.floating_base || p.stance_rows.empty()) {
    out.f_ref = Vector::Zero(nf);
  } else {
    const Vector wrench = t.mass_matrix.topRows(6) * out.a_ref + t.nonlinear_effects.head(6);
    Matrix carried = out.dynamics.topRightCorner(6, nf);
    if (!p.all_stance) carried = carried * p.carried.asDiagonal();
    out.f_ref = -least_squares(carried, wrench);
  }
  out.x_ref.resize(nv + nf);
  out.x_ref << out.a_ref, out.f_ref;
  const int first = nv - s_.na;
  out.tau_ref = out.dynamics.bottomRows(s_.na) * out.x_ref
                + t.nonlinear_effects.segment(first, s_.na);
}

std::optional<double> Tick::reference_objective(const Arrays& t, const Pattern& p,
                                                const Solution& out) const {
  const int first = s_.nv - s_.na;
  const Vector dynamics_residual = out.dynamics.topRows(first) * out.x_ref
                                   + t.nonlinear_effects.head(first);
  if (!std::isfinite(out.a_ref.sum() + out.f_ref.sum() + out.tau_ref.sum()
                     + dynamics_residual.sum()))
    return std::nullopt;
  double worst = std::max(max_abs(dynamics_residual), 0.0);
  if (s_.na) worst = std::max(worst, (out.tau_ref.cwiseAbs() - s_.effort_limit).maxCoeff());
  if (worst > kExactTol) return std::nullopt;
  const Vector residual = out.rows * out.a_ref - out.rhs;
  const Vector weighted = out.row_weights.cwiseProduct(residual);
  if (max_abs(out.rows.transpose() * weighted) > 0.5 * kStationaryTol) return std::nullopt;
  for (Index i = 0; i < residual.size(); ++i)
    if (out.row_weights[i] == 0.0) worst = std::max(worst, std::abs(residual[i]));
  if (out.f_ref.size()) {
    worst = std::max(worst, (force_lower_ - out.f_ref).cwiseMax(out.f_ref - force_upper_)
                                .maxCoeff());
    if (p.stance_cone.rows())
      worst = std::max(worst, (p.stance_cone * out.f_ref).maxCoeff());
  }
  for (size_t i = 0; i < s_.joint_bounds.size(); ++i) {
    const double a = out.a_ref[s_.joint_bounds[i]];
    worst = std::max(worst, std::max(t.joint_lower[i] - a, a - t.joint_upper[i]));
  }
  if (worst > kExactTol) return std::nullopt;
  return weighted.dot(residual);
}

void Tick::assemble(const Arrays& t, const Pattern& p, const Solution& out) {
  const int nv = s_.nv, na = s_.na, first = nv - na, n = s_.n();
  const auto effort = out.dynamics.bottomRows(na);
  const auto e = t.nonlinear_effects.segment(first, na);
  const Vector residual = out.tau_ref - e;
  const Matrix weighted_effort = s_.effort_weight.asDiagonal() * effort;
  Matrix hess = effort.transpose() * weighted_effort;
  Vector grad = weighted_effort.transpose() * residual;
  const Matrix weighted_rows = out.row_weights.asDiagonal() * out.rows;
  hess.topLeftCorner(nv, nv) += out.rows.transpose() * weighted_rows;
  grad.head(nv) += weighted_rows.transpose() * out.rhs;
  hess.diagonal() += diagonal_;
  grad += diagonal_.cwiseProduct(out.x_ref);
  qp_.H = 2.0 * hess;
  qp_.g = -2.0 * grad;
  constant_ = out.rhs.dot(out.row_weights.cwiseProduct(out.rhs))
              + diagonal_.dot(out.x_ref.cwiseProduct(out.x_ref))
              + residual.dot(s_.effort_weight.cwiseProduct(residual));
  qp_.A.topRows(first) = out.dynamics.topRows(first);
  qp_.b.head(first) = -t.nonlinear_effects.head(first);
  qp_.A.bottomRows(s_.nm()).setZero();
  qp_.b.tail(s_.nm()).setZero();
  for (int row : p.stance_rows) {
    qp_.A.row(first + row).head(nv) = t.motion_jacobian.row(row);
    qp_.b[first + row] = -t.motion_bias[row];
  }
  qp_.C.topRows(na) = effort;
  qp_.l.head(na) = -s_.effort_limit - e;
  qp_.u.head(na) = s_.effort_limit - e;
  qp_.C.bottomRows(cone_rows_.rows()) = cone_rows_;
  qp_.l.tail(cone_rows_.rows()).setConstant(-kInf);
  qp_.u.tail(cone_rows_.rows()).setZero();
  qp_.lb.head(nv).setConstant(-kInf);
  qp_.ub.head(nv).setConstant(kInf);
  qp_.lb.tail(n - nv) = force_lower_;
  qp_.ub.tail(n - nv) = force_upper_;
  for (size_t i = 0; i < s_.joint_bounds.size(); ++i) {
    qp_.lb[s_.joint_bounds[i]] = t.joint_lower[i];
    qp_.ub[s_.joint_bounds[i]] = t.joint_upper[i];
  }
}

bool Tick::qp_is_finite() const {
  const double data = qp_.H.sum() + qp_.g.sum() + qp_.A.sum() + qp_.b.sum() + qp_.C.sum();
  const double lower = qp_.l.sum() + qp_.lb.sum(), upper = qp_.u.sum() + qp_.ub.sum();
  return std::isfinite(data) && !std::isnan(lower) && !std::isnan(upper);
}

double Tick::objective(const Vector& x) const {
  return 0.5 * x.dot(qp_.H * x) + qp_.g.dot(x) + constant_;
}

double Tick::max_violation(const Vector& x) const {
  double worst = 0.0;
  if (qp_.b.size()) worst = max_abs(qp_.A * x - qp_.b);
  if (qp_.l.size()) {
    const Vector cx = qp_.C * x;
    worst = std::max(worst, (qp_.l - cx).cwiseMax(cx - qp_.u).maxCoeff());
  }
  if (x.size()) worst = std::max(worst, (qp_.lb - x).cwiseMax(x - qp_.ub).maxCoeff());
  return std::max(worst, 0.0);
}

// The equality-constrained optimum, fixed bounds eliminated (shortcuts.equality_optimum);
// false when its KKT matrix is singular or the answer is not finite.
bool Tick::equality_optimum(Vector& x) const {
  const Index n = s_.n();
  x = Vector::Zero(n);
  std::vector<Index> free;
  for (Index i = 0; i < n; ++i) {
    if (qp_.lb[i] == qp_.ub[i]) x[i] = qp_.lb[i];
    else free.push_back(i);
  }
  const Index nfree = free.size();
  const Vector rhs_y_all = qp_.b - qp_.A * x;
  const Vector hx = qp_.H * x;
  std::vector<Index> keep;
  for (Index r = 0; r < qp_.A.rows(); ++r) {
    bool nonzero = false;
    for (Index c : free) if (qp_.A(r, c) != 0.0) { nonzero = true; break; }
    if (nonzero) keep.push_back(r);
    else if (rhs_y_all[r] != 0.0) return false;  // 0 = b with b != 0
  }
  if (nfree == 0) return std::isfinite(x.sum());
  const Index m = keep.size();
  // H is positive definite on the free entries (every entry carries a task): the range-space
  // solve (Cholesky of H_ff, then of the Schur complement A H_ff^-1 A^T) is the KKT
  // system's solution at a fraction of an LU's cost; the LU answers when a factor fails.
  Matrix h_ff(nfree, nfree), a_f(m, nfree);
  Vector r1(nfree), r2(m);
  for (Index j = 0; j < nfree; ++j) {
    for (Index i = 0; i < nfree; ++i) h_ff(i, j) = qp_.H(free[i], free[j]);
    r1[j] = -qp_.g[free[j]] - hx[free[j]];
    for (Index r = 0; r < m; ++r) a_f(r, j) = qp_.A(keep[r], free[j]);
  }
  for (Index r = 0; r < m; ++r) r2[r] = rhs_y_all[keep[r]];
  Eigen::LLT<Matrix> h_llt(h_ff);
  if (h_llt.info() == Eigen::Success) {
    const Matrix w = h_llt.matrixL().solve(a_f.transpose());  // L^-1 A^T
    const Vector z = h_llt.matrixL().solve(r1);                // L^-1 r1
    Eigen::LLT<Matrix> s_llt(w.transpose() * w);
    if (s_llt.info() == Eigen::Success) {
      const Vector y = s_llt.solve(w.transpose() * z - r2);
      const Vector solution = h_llt.matrixU().solve(z - w * y);
      for (Index j = 0; j < nfree; ++j) x[free[j]] = solution[j];
      return std::isfinite(x.sum());
    }
  }
  Matrix kkt = Matrix::Zero(nfree + m, nfree + m);
  kkt.topLeftCorner(nfree, nfree) = h_ff;
  kkt.topRightCorner(nfree, m) = a_f.transpose();
  kkt.bottomLeftCorner(m, nfree) = a_f;
  Vector rhs(nfree + m);
  rhs << r1, r2;
  Eigen::PartialPivLU<Matrix> lu(kkt);
  if ((lu.matrixLU().diagonal().array() == 0.0).any()) return false;
  const Vector solution = lu.solve(rhs);
  for (Index j = 0; j < nfree; ++j) x[free[j]] = solution[j];
  return std::isfinite(x.sum());
}

bool Tick::proxqp_attempt(Solution& out) {
  using proxsuite::proxqp::dense::QP;
  const auto start = std::chrono::steady_clock::now();
  const int n = s_.n(), n_eq = s_.n_eq(), n_in = s_.n_in();
  const Matrix H = qp_.H, A = qp_.A, C = qp_.C;  // ProxQP reads column-major
  const Vector g = qp_.g, b = qp_.b, l = qp_.l, u = qp_.u, lb = qp_.lb, ub = qp_.ub;
  using proxsuite::nullopt;
  auto opt_mat = [&](const Matrix& m) {
    return m.rows() ? proxsuite::optional<proxsuite::proxqp::dense::MatRef<double>>(m)
                    : nullopt;
  };
  auto opt_vec = [&](const Vector& v, bool present) {
    return present ? proxsuite::optional<proxsuite::proxqp::dense::VecRef<double>>(v) : nullopt;
  };
  try {
    if (!solver_) {
      solver_ = std::make_unique<QP<double>>(n, n_eq, n_in, true);
      configure(*solver_, settings_);
      ++initializations;
      solver_->init(H, g, opt_mat(A), opt_vec(b, n_eq > 0), opt_mat(C), opt_vec(l, n_in > 0),
                    opt_vec(u, n_in > 0), lb, ub);
    } else {
      solver_->update(H, g, opt_mat(A), opt_vec(b, n_eq > 0), opt_mat(C),
                      opt_vec(l, n_in > 0), opt_vec(u, n_in > 0), lb, ub);
    }
    solver_->solve();
  } catch (const std::exception& exc) {
    solver_.reset();
    out.x = Vector::Constant(n, std::numeric_limits<double>::quiet_NaN());
    out.success = false;
    out.status = std::string("exception: ") + exc.what();
    out.iterations = -1;
    out.solve_time_s = seconds_since(start);
    out.objective = std::numeric_limits<double>::quiet_NaN();
    return false;
  }
  out.solve_time_s = seconds_since(start);
  const auto& results = solver_->results;
  out.x = results.x;
  const bool finite = std::isfinite(out.x.sum());
  const auto status = results.info.status;
  out.success = finite && status == proxsuite::proxqp::QPSolverOutput::PROXQP_SOLVED;
  out.status = status_name(status);
  out.iterations = static_cast<int>(results.info.iter);
  out.objective = finite ? results.info.objValue + constant_
                         : std::numeric_limits<double>::quiet_NaN();
  if (!out.success) solver_.reset();  // never warm start from a failed result
  return out.success;
}

// wbc.qp.solvers.ProxsuiteSolver.solve: a failed warm start is retried once cold.
void Tick::proxqp_solve(Solution& out) {
  const auto start = std::chrono::steady_clock::now();
  const bool warm = settings_.warm_start && solver_ != nullptr;
  if (retry_cold_once([&] { return proxqp_attempt(out); }, warm, cold_retries,
                      out.iterations))
    out.solve_time_s = seconds_since(start);  // both attempts (one sets its own)
}

void Tick::solve(const Arrays& t, bool shortcuts, Solution& out) {
  const Pattern& p = pattern(t);
  // the force bounds: the stance pattern's, under this tick's caps where given (a cap
  // below a lower bound lowers it: a contact ramping in may carry less than its minimum)
  force_lower_ = p.force_lower;
  force_upper_ = p.force_upper;
  if (t.force_upper) {
    force_upper_ = force_upper_.cwiseMin(ConstVectorMap(t.force_upper, s_.nf()));
    force_lower_ = force_lower_.cwiseMin(force_upper_);
  }
  tool_acceleration(t, out);
  consistent_reference(t, p, out);
  const auto start = std::chrono::steady_clock::now();
  out.assembly_time_s = 0.0;
  const std::optional<double> reference =
      shortcuts ? reference_objective(t, p, out) : std::nullopt;
  if (reference) {
    out.x = out.x_ref;
    out.success = true;
    out.status = "reference";
    out.iterations = 0;
    out.objective = *reference;
    out.path = Path::reference;
    out.solve_time_s = seconds_since(start);
  } else {
    const auto assembly = std::chrono::steady_clock::now();
    assemble(t, p, out);
    out.assembly_time_s = seconds_since(assembly);
    const auto solve_start = std::chrono::steady_clock::now();
    Vector x;
    if (!qp_is_finite()) {
      out.x = Vector::Constant(s_.n(), std::numeric_limits<double>::quiet_NaN());
      out.success = false;
      out.status = "non-finite QP data";
      out.iterations = 0;
      out.solve_time_s = 0.0;
      out.objective = std::numeric_limits<double>::quiet_NaN();
      out.path = Path::qp;
    } else if (shortcuts && equality_optimum(x) && max_violation(x) <= kExactTol) {
      out.x = x;
      out.success = true;
      out.status = "equality";
      out.iterations = 0;
      out.objective = objective(x);
      out.path = Path::equality;
      out.solve_time_s = seconds_since(solve_start);
    } else {
      proxqp_solve(out);
      out.path = Path::qp;
    }
  }
  const int first = s_.nv - s_.na;
  out.tau = out.dynamics.bottomRows(s_.na) * out.x + t.nonlinear_effects.segment(first, s_.na);
  // ToolMapping.force: F = (J_m M_mm^-1 J_m^T)^-1 (J a + drift)
  const Eigen::Index k = out.a_des.size();
  out.applied_force.setConstant(k, std::numeric_limits<double>::quiet_NaN());
  if (out.x.allFinite()) {
    const Eigen::LLT<Matrix> llt(out.inverse_lambda);
    if (llt.info() == Eigen::Success)
      out.applied_force = llt.solve(t.tool_jacobian * out.x.head(s_.nv) + out.drift);
  }
}

}  // namespace l1wbc
