// See allocate_step.hpp.
#include "allocate_step.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "../../legged/native/trunk_pd.hpp"

namespace l1wbc {

AllocateStep::AllocateStep(Tick& tick, DynamicsPass& pass, AllocateSpec spec)
    : tick_(tick), pass_(pass), spec_(std::move(spec)) {
  const Structure& s = tick_.structure();
  if (pass_.nv() != s.nv || spec_.q_nominal.size() != pass_.nq())
    throw std::invalid_argument("AllocateStep: the pass, the tick and q_nominal disagree");
  if (spec_.bound_q.size() != spec_.bound_v.size() ||
      Index(spec_.bound_q.size()) != spec_.q_min.size() ||
      spec_.q_min.size() != spec_.q_max.size() ||
      spec_.bound_q.size() != s.joint_bounds.size())
    throw std::invalid_argument("AllocateStep: the joint bounds disagree with the tick's");
  if (spec_.effort_limit.size() != s.na || spec_.saturation_level.size() != s.na)
    throw std::invalid_argument("AllocateStep: effort_limit and saturation_level need na "
                                "entries");
  if (spec_.trunk_realized && !s.floating_base)
    throw std::invalid_argument("AllocateStep: a trunk loop needs a floating base");
  if (spec_.trunk != s.floating_base)
    throw std::invalid_argument("AllocateStep: a trunk PD needs a floating base");
  const size_t nc = s.force_dims.size();
  stance_.reset(new bool[nc > 0 ? nc : 1]);
  for (size_t c = 0; c < nc; ++c) stance_[c] = true;
  swing_ = RowMatrix::Constant(Index(nc), 3, std::numeric_limits<double>::quiet_NaN());
  mass_.resize(s.nv, s.nv);
  dq_.resize(s.nv);
}

void AllocateStep::step(const double* q, const double* v, const double* F, const double* J,
                        const double* Jb, const double* frame_jacobians,
                        const double* frame_biases, int k, const TickPlan& plan,
                        bool shortcuts, Solution& solution, AllocateOut& out) {
  const auto start = std::chrono::steady_clock::now();
  const Structure& s = tick_.structure();
  const Index nv = s.nv, nf = s.nf(), nb = Index(spec_.bound_q.size());
  // the allocator's input check (QPAllocator.allocate): one number, into which NaN and inf
  // propagate
  const ConstVectorMap force(F, k), config(q, spec_.q_nominal.size()), speed(v, nv);
  out.finite_input = std::isfinite(force.dot(force) + config.dot(config) + speed.dot(speed) +
                                   ConstVectorMap(J, Index(k) * nv).sum());
  out.ok = false;
  if (!out.finite_input) return;
  const double* Jc = frame_jacobians + Index(spec_.contact_row) * nv;
  const double* Jcb = frame_biases + spec_.contact_row;
  // M and h (one buffer: M row-major, then h)
  out.mass_matrix_rows.resize(nv * nv + nv);
  pass_.dynamics(q, v, out.mass_matrix_rows.data());
  out.nonlinear_effects = out.mass_matrix_rows.tail(nv);
  // the posture PD, its trunk rows the trunk PD's
  pass_.difference(q, spec_.q_nominal.data(), dq_.data());
  out.posture_acceleration.resize(nv);
  for (Index i = 0; i < nv; ++i)
    out.posture_acceleration[i] = spec_.posture_kp * dq_[i] - spec_.posture_kd * v[i];
  if (spec_.trunk && plan.trunk_acceleration != nullptr)
    std::copy(plan.trunk_acceleration, plan.trunk_acceleration + 6,
              out.posture_acceleration.data());
  else if (spec_.trunk)
    trunk_pd(q, v, spec_.trunk_path, spec_.start_translation, spec_.start_rotation,
             spec_.trunk_kp, spec_.trunk_kd, nullptr, out.posture_acceleration.data());
  // the joint-limit bounds (wbc.qp.terms.JointLimits.bounds)
  out.joint_lower.resize(nb);
  out.joint_upper.resize(nb);
  for (Index i = 0; i < nb; ++i) {
    const double drift = q[spec_.bound_q[i]] + v[spec_.bound_v[i]] * spec_.horizon;
    out.joint_lower[i] = 2.0 * (spec_.q_min[i] - drift) / spec_.horizon_squared;
    out.joint_upper[i] = 2.0 * (spec_.q_max[i] - drift) / spec_.horizon_squared;
  }
  out.prepare_time_s = seconds_since(start);
  const Arrays arrays{ConstRowMap(out.mass_matrix_rows.data(), nv, nv),
                      ConstVectorMap(out.nonlinear_effects.data(), nv),
                      ConstVectorMap(F, k),
                      ConstRowMap(J, k, nv),
                      ConstVectorMap(Jb, k),
                      ConstRowMap(Jc, nf, nv),
                      ConstVectorMap(Jcb, nf),
                      plan.stance != nullptr ? plan.stance : stance_.get(),
                      ConstRowMap(plan.swing_target != nullptr ? plan.swing_target
                                                               : swing_.data(),
                                  swing_.rows(), 3),
                      ConstVectorMap(out.posture_acceleration.data(), nv),
                      plan.force_plan,
                      ConstVectorMap(out.joint_lower.data(), nb),
                      ConstVectorMap(out.joint_upper.data(), nb),
                      plan.force_upper,
                      ConstRowMap(Jc, nf, nv),
                      ConstVectorMap(Jcb, nf)};
  tick_.solve(arrays, shortcuts, solution);
  out.violation = solution.path == Path::qp && solution.success
                      ? tick_.max_violation(solution.x) : 0.0;
  out.ok = solution.success && out.violation <= spec_.feasibility_tol &&
           solution.x.allFinite() && solution.tau.allFinite();
  out.tau_clipped = solution.tau.cwiseMax(-spec_.effort_limit).cwiseMin(spec_.effort_limit);
  out.saturated = (out.tau_clipped.cwiseAbs().array() >= spec_.saturation_level.array()).any();
  out.trunk_realized.resize(spec_.trunk_realized ? 3 : 0);
  if (spec_.trunk_realized && out.ok)
    trunk_acceleration(q, v, solution.x.data(), out.trunk_realized.data());
  else
    out.trunk_realized.setConstant(std::numeric_limits<double>::quiet_NaN());
}

}  // namespace l1wbc
