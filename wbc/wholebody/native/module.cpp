// Python bindings of the compiled seam (nanobind): _l1wbc_tick.Tick, and the compiled
// Pinocchio pass _l1wbc_tick.DynamicsPass (robots/native/, wrapped by robots/compiled_pass.py).
//
// One call per tick: the tick's arrays in (numpy, read in place), a tuple of fresh numpy
// arrays and scalars out (wbc/wholebody/native.py turns it into a TickSolution). The QP
// buffers are the caller's DenseQP arrays, written in place, so the Python side checks a
// solution against the QP it solved exactly as on its own path.
#include <algorithm>
#include <array>
#include <initializer_list>
#include <limits>
#include <memory>
#include <stdexcept>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/tuple.h>

#include <proxsuite/config.hpp>

#include "tick.hpp"
#include "../../qp/native/realized_force.hpp"
#include "../../../l1/native/l1_kernel.hpp"
#include "../../legged/native/gait_step_module.hpp"

#ifdef L1WBC_WITH_PINOCCHIO
#include "../../../robots/native/contact_step_module.hpp"
#include "../../../robots/native/dynamics_pass.hpp"
#include "../../legged/native/trunk_pd.hpp"
#include "allocate_step.hpp"
#endif

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using l1wbc::ConstRowMap;
using l1wbc::ConstVectorMap;
using l1wbc::Matrix;
using l1wbc::RowMap;
using l1wbc::RowMatrix;
using l1wbc::Vector;
using l1wbc::VectorMap;

using In1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using In2Strided = nb::ndarray<const double, nb::ndim<2>, nb::device::cpu>;
using Out1 = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Out2 = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Ints = nb::ndarray<const long, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Bools = nb::ndarray<const bool, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

Vector vec(const In1& a) { return ConstVectorMap(a.data(), a.shape(0)); }
Matrix mat(const In2& a) { return ConstRowMap(a.data(), a.shape(0), a.shape(1)); }
ConstRowMap view(const In2& a) { return ConstRowMap(a.data(), a.shape(0), a.shape(1)); }
ConstVectorMap view(const In1& a) { return ConstVectorMap(a.data(), a.shape(0)); }
std::vector<int> ints(const Ints& a) { return std::vector<int>(a.data(), a.data() + a.shape(0)); }

// A tick's solution as one fresh numpy buffer (creating one array costs microseconds), in
// the order of wbc/wholebody/native.py's layout: its vectors, its matrices row by row, then
// the caller's extra vectors.
nb::object pack(const l1wbc::Solution& o, std::initializer_list<const Vector*> extra) {
  const Vector* vectors[] = {&o.a_des, &o.drift, &o.a_ref, &o.f_ref, &o.tau_ref, &o.x_ref,
                             &o.rhs, &o.row_weights, &o.x, &o.tau, &o.applied_force};
  const Matrix* matrices[] = {&o.inverse_lambda, &o.rows, &o.dynamics};
  size_t total = 0;
  for (const Vector* v : vectors) total += v->size();
  for (const Matrix* m : matrices) total += m->size();
  for (const Vector* v : extra) total += v->size();
  auto* data = new double[total > 0 ? total : 1];
  double* at = data;
  for (const Vector* v : vectors) { VectorMap(at, v->size()) = *v; at += v->size(); }
  for (const Matrix* m : matrices) {
    RowMap(at, m->rows(), m->cols()) = *m;
    at += m->size();
  }
  for (const Vector* v : extra) { VectorMap(at, v->size()) = *v; at += v->size(); }
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(data, {total}, owner));
}

class PyTick {
 public:
  PyTick(int nv, int na, const Ints& manipulator, std::vector<int> force_dims,
         std::vector<int> motion_dims, std::vector<In2> cones, const In1& stance_lower,
         const In1& stance_upper,
         const In1& force_weight, const In1& tool_weight, const In1& trunk_weight,
         const In1& posture_weight, const In1& effort_weight, const In1& swing_weight,
         const In1& projection_inverse_weight, const In1& effort_limit,
         const Ints& joint_bounds, bool floating_base, double eps_abs, double eps_rel,
         int max_iter, bool check_duality_gap, bool warm_start, bool equality_initial_guess,
         double eps_infeasible, Out2 H, Out1 g, Out2 A, Out1 b, Out2 C, Out1 l, Out1 u, Out1 lb, Out1 ub)
      : tick_(
            [&] {
              l1wbc::Structure s;
              s.nv = nv; s.na = na;
              s.manipulator = ints(manipulator);
              s.force_dims = std::move(force_dims);
              s.motion_dims = std::move(motion_dims);
              for (const In2& cone : cones) s.cones.push_back(mat(cone));
              s.stance_lower = vec(stance_lower); s.stance_upper = vec(stance_upper);
              s.force_weight = vec(force_weight); s.tool_weight = vec(tool_weight);
              s.trunk_weight = vec(trunk_weight); s.posture_weight = vec(posture_weight);
              s.effort_weight = vec(effort_weight); s.swing_weight = vec(swing_weight);
              s.projection_inverse_weight = vec(projection_inverse_weight);
              s.effort_limit = vec(effort_limit);
              s.joint_bounds = ints(joint_bounds);
              s.floating_base = floating_base;
              check(s, H, A, C);
              return s;
            }(),
            l1wbc::SolverSettings{eps_abs, eps_rel, max_iter, check_duality_gap, warm_start,
                                  equality_initial_guess, eps_infeasible},
            l1wbc::QPBuffers{RowMap(H.data(), H.shape(0), H.shape(1)),
                             VectorMap(g.data(), g.shape(0)),
                             RowMap(A.data(), A.shape(0), A.shape(1)),
                             VectorMap(b.data(), b.shape(0)),
                             RowMap(C.data(), C.shape(0), C.shape(1)),
                             VectorMap(l.data(), l.shape(0)), VectorMap(u.data(), u.shape(0)),
                             VectorMap(lb.data(), lb.shape(0)),
                             VectorMap(ub.data(), ub.shape(0))}) {}

  nb::tuple solve(const In2& M, const In1& h, const In1& F, const In2& J, const In1& Jb,
                  const In2& Jc, const In1& Jcb, const Bools& stance, const In2& swing,
                  const In1& a_post, std::optional<In1> force_plan, const In1& joint_lower,
                  const In1& joint_upper, bool shortcuts, std::optional<In1> force_upper,
                  std::optional<In2> motion_jacobian, std::optional<In1> motion_bias) {
    const auto& s = tick_.structure();
    const Eigen::Index nv = s.nv, nf = s.nf(), nm = s.nm(), nc = s.force_dims.size();
    expect(M.shape(0) == size_t(nv) && M.shape(1) == size_t(nv), "mass_matrix");
    expect(h.shape(0) == size_t(nv), "nonlinear_effects");
    expect(J.shape(1) == size_t(nv) && J.shape(0) == F.shape(0) && Jb.shape(0) == F.shape(0),
           "tool_jacobian");
    expect(Jc.shape(0) == size_t(nf) && Jc.shape(1) == size_t(nv) && Jcb.shape(0) == size_t(nf),
           "contact_jacobian");
    // a sole's motion rows are its own; a point foot's are its contact rows
    const In2& Jm = motion_jacobian ? *motion_jacobian : Jc;
    const In1& Jmb = motion_bias ? *motion_bias : Jcb;
    expect(Jm.shape(0) == size_t(nm) && Jm.shape(1) == size_t(nv) && Jmb.shape(0) == size_t(nm),
           "motion_jacobian");
    expect(stance.shape(0) == size_t(nc) && swing.shape(0) == size_t(nc) &&
               swing.shape(1) == 3, "stance");
    expect(a_post.shape(0) == size_t(nv), "posture_acceleration");
    expect(!force_plan || force_plan->shape(0) == size_t(nf), "force_plan");
    expect(!force_upper || force_upper->shape(0) == size_t(nf), "force_upper");
    expect(joint_lower.shape(0) == s.joint_bounds.size() &&
               joint_upper.shape(0) == s.joint_bounds.size(), "joint_lower");
    const l1wbc::Arrays t{view(M), view(h), view(F), view(J), view(Jb), view(Jc), view(Jcb),
                          stance.data(), view(swing), view(a_post),
                          force_plan ? force_plan->data() : nullptr, view(joint_lower),
                          view(joint_upper), force_upper ? force_upper->data() : nullptr,
                          view(Jm), view(Jmb)};
    {
      nb::gil_scoped_release release;
      tick_.solve(t, shortcuts, out_);
    }
    nb::object buffer = pack(out_, {});
    const auto& o = out_;
    return nb::make_tuple(buffer, static_cast<int>(o.rows.rows()), o.success, o.status,
                          o.iterations, o.solve_time_s, o.assembly_time_s, o.objective,
                          static_cast<int>(o.path));
  }

  void reset() { tick_.reset(); }
  l1wbc::Tick& tick() { return tick_; }
  int initializations() const { return tick_.initializations; }
  int cold_retries() const { return tick_.cold_retries; }

 private:
  static void expect(bool ok, const char* field) {
    if (!ok) throw nb::value_error((std::string("TickArrays.") + field +
                                    " has the wrong shape for this structure").c_str());
  }
  static void check(const l1wbc::Structure& s, const Out2& H, const Out2& A, const Out2& C) {
    const size_t n = s.n();
    if (H.shape(0) != n || H.shape(1) != n || A.shape(0) != size_t(s.n_eq()) ||
        A.shape(1) != n || C.shape(0) != size_t(s.n_in()) || C.shape(1) != n)
      throw nb::value_error("the QP buffers do not match the tick structure");
  }

  l1wbc::Tick tick_;
  l1wbc::Solution out_;
};


/// wbc.qp.fixed_base.QPForceAllocator's tick compiled (wbc/qp/native/realized_force.hpp):
/// one call from J and F to one fresh buffer [x (na); tau (na); applied (k)] and scalars.
class PyRealizedForce {
 public:
  PyRealizedForce(const In2& selection, bool full_actuation, const In1& limit,
                  const In1& saturation_level, double regularization, const In1& weight,
                  double feasibility_tol, double eps_abs, double eps_rel, int max_iter,
                  bool check_duality_gap, bool warm_start, bool equality_initial_guess,
                  double eps_infeasible)
      : force_(l1wbc::ForceStructure{mat(selection), full_actuation, vec(limit),
                                     vec(saturation_level), regularization, vec(weight),
                                     feasibility_tol},
               l1wbc::SolverSettings{eps_abs, eps_rel, max_iter, check_duality_gap,
                                     warm_start, equality_initial_guess, eps_infeasible}),
        na_(selection.shape(0)), nv_(selection.shape(1)), k_(weight.shape(0)) {}

  // J may be strided (the kinematics' task Jacobian is a view): copied here, which costs
  // less than nanobind's conversion to a contiguous numpy array.
  nb::tuple solve(const In2Strided& J, const In1& F, const In1& q, const In1& v,
                  std::optional<In1> tau_null, std::optional<In2> force_map, bool shortcuts) {
    if (J.shape(0) != k_ || J.shape(1) != nv_ || F.shape(0) != k_)
      throw nb::value_error("RealizedForce.solve: J must be (k, nv) and F (k,)");
    jacobian_.resize(k_, nv_);
    for (size_t r = 0; r < k_; ++r)
      for (size_t c = 0; c < nv_; ++c) jacobian_(r, c) = J(r, c);
    if (tau_null && tau_null->shape(0) != na_)
      throw nb::value_error("RealizedForce.solve: tau_null must have na entries");
    if (force_map && (force_map->shape(0) != k_ || force_map->shape(1) != nv_))
      throw nb::value_error("RealizedForce.solve: force_map must be (k, nv)");
    auto& o = out_;
    const ConstRowMap jacobian(jacobian_.data(), k_, nv_);
    force_.solve(jacobian, view(F), view(q), view(v), tau_null ? tau_null->data() : nullptr,
                 force_map ? force_map->data() : nullptr, shortcuts, o);
    const size_t total = 2 * na_ + k_;
    auto* data = new double[total];
    const double nan = std::numeric_limits<double>::quiet_NaN();
    std::fill(data, data + total, nan);
    if (size_t(o.x.size()) == na_) l1wbc::VectorMap(data, na_) = o.x;
    if (o.success) {
      l1wbc::VectorMap(data + na_, na_) = o.tau;
      l1wbc::VectorMap(data + 2 * na_, k_) = o.applied;
    }
    nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    nb::object buffer = nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(data, {total}, owner));
    return nb::make_tuple(buffer, o.success, o.status, o.iterations, o.prepare_time_s,
                          o.build_time_s, o.solve_time_s, o.objective,
                          static_cast<int>(o.path), o.saturated);
  }

  void reset() { force_.reset(); }
  int initializations() const { return force_.initializations; }
  int cold_retries() const { return force_.cold_retries; }

 private:
  l1wbc::RealizedForce force_;
  l1wbc::ForceSolution out_;
  RowMatrix jacobian_;
  size_t na_, nv_, k_;
};

/// l1/controller.py's compiled step (l1/native/l1_kernel.hpp): the state stays here; a
/// tick's compute() returns one fresh buffer [u (m); sigma (n); error (n)].
class PyL1Kernel {
 public:
  PyL1Kernel(const In2& ad, const In2& bd, const In2& bd_applied, const In2& af,
             const In2& bf, const In2& cf, const In2& df, const In2& gamma,
             int steps_per_adaptation)
      : kernel_(mat(ad), mat(bd), mat(bd_applied), mat(af), mat(bf), mat(cf), mat(df),
                mat(gamma), steps_per_adaptation) {}

  void reset(const In1& x0) {
    if (x0.shape(0) != size_t(kernel_.n())) throw nb::value_error("L1Kernel.reset: x0 size");
    kernel_.reset(x0.data());
  }

  void set_state(const In1& x_hat, const In1& filter_state) {
    if (x_hat.shape(0) != size_t(kernel_.n()) ||
        filter_state.shape(0) != size_t(kernel_.filter_order()))
      throw nb::value_error("L1Kernel.set_state: x_hat or filter_state has the wrong size");
    kernel_.set_state(x_hat.data(), filter_state.data());
  }

  nb::object compute(const In1& x, const In1& drive) {
    const size_t n = kernel_.n(), m = kernel_.m();
    if (x.shape(0) != n || drive.shape(0) + n != size_t(kernel_.inputs()))
      throw nb::value_error("L1Kernel.compute: x or drive has the wrong size");
    const size_t total = m + 2 * n;
    std::unique_ptr<double[]> buffer(new double[total]);
    kernel_.compute(x.data(), drive.data(), buffer.get());
    double* data = buffer.release();
    nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(data, {total}, owner));
  }

  void commit(std::optional<In1> applied) {
    if (applied && applied->shape(0) != size_t(kernel_.m()))
      throw nb::value_error("L1Kernel.commit: applied has the wrong size");
    try {
      kernel_.commit(applied ? applied->data() : nullptr);
    } catch (const std::logic_error& exc) {
      throw std::runtime_error(exc.what());
    }
  }

  nb::object x_hat() const { return copy(kernel_.x_hat()); }
  nb::object sigma() const { return copy(kernel_.sigma()); }
  nb::object filter_state() const { return copy(kernel_.filter_state()); }
  long steps() const { return kernel_.steps(); }

 private:
  static nb::object copy(const Eigen::VectorXd& values) {
    const size_t size = values.size();
    std::unique_ptr<double[]> buffer(new double[size > 0 ? size : 1]);
    std::copy(values.data(), values.data() + size, buffer.get());
    double* data = buffer.release();
    nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(data, {size}, owner));
  }

  l1wbc::L1Kernel kernel_;
};

#ifdef L1WBC_WITH_PINOCCHIO
class PyDynamicsPass {
 public:
  PyDynamicsPass(std::vector<int> kinds, std::vector<int> parents, std::vector<double> placements,
                 std::vector<double> axes, std::vector<double> inertias,
                 std::vector<double> armature, std::vector<double> gravity,
                 std::vector<int> frame_joints, std::vector<double> frame_placements, int nq,
                 int nv)
      : pass_([&] {
          l1wbc::ModelSpec s = l1wbc::model_spec(
              std::move(kinds), std::move(parents), std::move(placements), std::move(axes),
              std::move(inertias), std::move(armature), gravity, nq, nv);
          s.frame_joints = std::move(frame_joints);
          s.frame_placements = std::move(frame_placements);
          return s;
        }()) {}

  /// The frames' kinematics at (q, v): a fresh buffer (DynamicsPass::kinematics_size()).
  nb::object kinematics(const In1& q, const In1& v) {
    return run(q, v, pass_.kinematics_size(), &l1wbc::DynamicsPass::kinematics);
  }

  /// M and h at (q, v): a fresh buffer (DynamicsPass::dynamics_size()).
  nb::object dynamics(const In1& q, const In1& v) {
    return run(q, v, pass_.dynamics_size(), &l1wbc::DynamicsPass::dynamics);
  }

  int nq() const { return pass_.nq(); }
  int nv() const { return pass_.nv(); }
  int frames() const { return pass_.frames(); }
  l1wbc::DynamicsPass& pass() { return pass_; }

 private:
  using Step = void (l1wbc::DynamicsPass::*)(const double*, const double*, double*);
  nb::object run(const In1& q, const In1& v, size_t total, Step step) {
    if (q.shape(0) != size_t(pass_.nq()) || v.shape(0) != size_t(pass_.nv()))
      throw nb::value_error("DynamicsPass: q or v has the wrong size");
    std::unique_ptr<double[]> buffer(new double[total]);
    // the GIL stays held: the pass writes its own pinocchio::Data, shared by every caller
    // of this robot, and takes a few microseconds (nothing to gain by releasing it)
    (pass_.*step)(q.data(), v.data(), buffer.get());
    double* data = buffer.release();
    nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(data, {total}, owner));
  }

  l1wbc::DynamicsPass pass_;
};

/// qp_wbc's allocate with every foot down (allocate_step.hpp), on a Tick and a
/// DynamicsPass of Python's; the built-in tasks' and contacts' targets are written in place.
class PyAllocateStep {
 public:
  // targets: (the task's or contact's target array, its source: 0 a_des, 1 a_ref, 2 f_ref,
  // 3 tau_ref, and the source's entries it takes)
  PyAllocateStep(nb::object tick, nb::object pass, const In1& q_nominal, double posture_kp,
                 double posture_kd, bool trunk, double trunk_kp, double trunk_kd,
                 const std::array<double, 9>& trunk_path, const In1& start_translation,
                 const In2& start_rotation, const Ints& bound_q, const Ints& bound_v,
                 const In1& q_min, const In1& q_max, double horizon, double horizon_squared,
                 const In1& effort_limit, const In1& saturation_level,
                 double feasibility_tol, int contact_row, bool trunk_realized,
                 std::vector<std::tuple<Out1, int, Ints>> targets)
      : tick_object_(tick), pass_object_(pass),
        step_(nb::cast<PyTick&>(tick).tick(), nb::cast<PyDynamicsPass&>(pass).pass(), [&] {
          if (start_translation.shape(0) != 3 || start_rotation.shape(0) != 3 ||
              start_rotation.shape(1) != 3)
            throw nb::value_error("AllocateStep: the start pose needs 3 and 3 x 3 entries");
          l1wbc::AllocateSpec s;
          s.q_nominal = vec(q_nominal);
          s.posture_kp = posture_kp; s.posture_kd = posture_kd;
          s.trunk = trunk; s.trunk_kp = trunk_kp; s.trunk_kd = trunk_kd;
          std::copy(trunk_path.begin(), trunk_path.end(), s.trunk_path);
          std::copy(start_translation.data(), start_translation.data() + 3, s.start_translation);
          std::copy(start_rotation.data(), start_rotation.data() + 9, s.start_rotation);
          s.bound_q = ints(bound_q); s.bound_v = ints(bound_v);
          s.q_min = vec(q_min); s.q_max = vec(q_max);
          s.horizon = horizon; s.horizon_squared = horizon_squared;
          s.effort_limit = vec(effort_limit);
          s.saturation_level = vec(saturation_level);
          s.feasibility_tol = feasibility_tol;
          s.contact_row = contact_row;
          s.trunk_realized = trunk_realized;
          return s;
        }()) {
    const l1wbc::Structure& structure = nb::cast<PyTick&>(tick).tick().structure();
    tick_nf_ = structure.nf();
    tick_nc_ = int(structure.force_dims.size());
    for (auto& [array, source, rows] : targets) {
      const long sizes[] = {long(structure.tool_weight.size()), long(structure.nv),
                            long(structure.nf()), long(structure.na)};  // a_des, a_ref, ...
      if (source < 0 || source > 3 || array.shape(0) != rows.shape(0))
        throw nb::value_error("AllocateStep: a target's source or its rows");
      for (size_t i = 0; i < rows.shape(0); ++i)
        if (rows.data()[i] < 0 || rows.data()[i] >= sizes[source])
          throw nb::value_error("AllocateStep: a target's row is out of range");
      targets_.push_back(Target{array, source, ints(rows)});
    }
  }

  nb::tuple step(const In1& q, const In1& v, const In1& F, const In2& J, const In1& Jb,
                 const In2& frame_jacobians, const In1& frame_biases, bool shortcuts,
                 std::optional<Bools> stance, std::optional<In2> swing_target,
                 std::optional<In1> trunk_acceleration, std::optional<In1> force_plan,
                 std::optional<In1> force_upper) {
    const auto& s = step_.spec();
    const size_t nv = J.shape(1), k = F.shape(0), nf = size_t(tick_nf_), nc = size_t(tick_nc_);
    const size_t rows = size_t(s.contact_row) + nf;
    if (q.shape(0) != size_t(s.q_nominal.size()) || v.shape(0) != nv || J.shape(0) != k ||
        Jb.shape(0) != k || frame_jacobians.shape(1) != nv ||
        frame_jacobians.shape(0) < rows || frame_biases.shape(0) < rows)
      throw nb::value_error("AllocateStep.step: q, v, F, J or the frames' rows disagree");
    if ((stance && stance->shape(0) != nc) ||
        (swing_target && (swing_target->shape(0) != nc || swing_target->shape(1) != 3)) ||
        (trunk_acceleration && trunk_acceleration->shape(0) != 6) ||
        (force_plan && force_plan->shape(0) != nf) || (force_upper && force_upper->shape(0) != nf))
      throw nb::value_error("AllocateStep.step: the plan's stance, swing_target, "
                            "trunk_acceleration, force_plan or force_upper has the wrong shape");
    l1wbc::TickPlan plan;
    if (stance) plan.stance = stance->data();
    if (swing_target) plan.swing_target = swing_target->data();
    if (trunk_acceleration) plan.trunk_acceleration = trunk_acceleration->data();
    if (force_plan) plan.force_plan = force_plan->data();
    if (force_upper) plan.force_upper = force_upper->data();
    try {
      step_.step(q.data(), v.data(), F.data(), J.data(), Jb.data(), frame_jacobians.data(),
                 frame_biases.data(), int(k), plan, shortcuts, solution_, out_);
    } catch (const std::runtime_error& exc) {  // a singular system: Python redoes the tick
      return nb::make_tuple(nb::none(), std::string(exc.what()));
    }
    if (!out_.finite_input) return nb::make_tuple(nb::none(), std::string("non-finite input"));
    const auto& o = solution_;
    for (Target& target : targets_) {
      const Vector& source = target.source == 0 ? o.a_des : target.source == 1 ? o.a_ref
                             : target.source == 2 ? o.f_ref : o.tau_ref;
      double* data = target.array.data();
      for (size_t i = 0; i < target.rows.size(); ++i) data[i] = source[target.rows[i]];
    }
    nb::object buffer = pack(o, {&out_.tau_clipped, &out_.mass_matrix_rows,
                                 &out_.posture_acceleration, &out_.joint_lower,
                                 &out_.joint_upper, &out_.trunk_realized});
    return nb::make_tuple(buffer, static_cast<int>(o.rows.rows()), out_.ok, o.success,
                          o.status, o.iterations, o.solve_time_s, o.assembly_time_s,
                          o.objective, static_cast<int>(o.path), out_.violation,
                          out_.prepare_time_s, out_.saturated);
  }

 private:
  struct Target {
    Out1 array;
    int source;
    std::vector<int> rows;
  };
  nb::object tick_object_, pass_object_;  // (kept alive: the step holds references)
  l1wbc::AllocateStep step_;
  l1wbc::Solution solution_;
  l1wbc::AllocateOut out_;
  std::vector<Target> targets_;
  int tick_nf_ = 0, tick_nc_ = 0;
};

nb::object trunk_pd(const In1& q, const In1& v, const std::array<double, 9>& path,
                    const In1& start_translation, const In2& start_rotation, double kp,
                    double kd, std::optional<In1> loop) {
  if (q.shape(0) < 7 || v.shape(0) < 6 || start_translation.shape(0) != 3 ||
      start_rotation.shape(0) != 3 || start_rotation.shape(1) != 3 ||
      (loop && loop->shape(0) != 3))
    throw nb::value_error("trunk_pd: q needs 7 entries, v 6, the start pose 3 and 3 x 3, "
                          "the loop 3");
  std::unique_ptr<double[]> buffer(new double[6]);
  l1wbc::trunk_pd(q.data(), v.data(), path.data(), start_translation.data(),
                  start_rotation.data(), kp, kd, loop ? loop->data() : nullptr, buffer.get());
  double* data = buffer.release();
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(data, {6}, owner));
}

nb::object owned_vector(std::unique_ptr<double[]> buffer, size_t size) {
  double* data = buffer.release();
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(data, {size}, owner));
}

nb::object trunk_state(const In1& q, const In1& v) {
  if (q.shape(0) < 7 || v.shape(0) < 6)
    throw nb::value_error("trunk_state: q needs 7 entries, v 6");
  std::unique_ptr<double[]> buffer(new double[6]);
  l1wbc::trunk_state(q.data(), v.data(), buffer.get());
  return owned_vector(std::move(buffer), 6);
}

nb::object trunk_acceleration(const In1& q, const In1& v, const In1& a) {
  if (q.shape(0) < 7 || v.shape(0) < 6 || a.shape(0) < 6)
    throw nb::value_error("trunk_acceleration: q needs 7 entries, v and a 6");
  std::unique_ptr<double[]> buffer(new double[3]);
  l1wbc::trunk_acceleration(q.data(), v.data(), a.data(), buffer.get());
  return owned_vector(std::move(buffer), 3);
}
#endif

}  // namespace

NB_MODULE(_l1wbc_tick, m) {
  m.doc() = "The whole-body tick's seam compiled (see wbc/wholebody/native.py).";
  m.attr("PROXSUITE_VERSION") = PROXSUITE_VERSION;
  m.attr("EIGEN_VERSION") = std::to_string(EIGEN_WORLD_VERSION) + "." +
                            std::to_string(EIGEN_MAJOR_VERSION) + "." +
                            std::to_string(EIGEN_MINOR_VERSION);
  nb::class_<PyTick>(m, "Tick")
      .def(nb::init<int, int, const Ints&, std::vector<int>, std::vector<int>,
                    std::vector<In2>, const In1&,
                    const In1&, const In1&, const In1&, const In1&, const In1&, const In1&,
                    const In1&, const In1&, const In1&, const Ints&, bool, double, double, int,
                    bool, bool, bool, double, Out2, Out1, Out2, Out1, Out2, Out1, Out1, Out1,
                    Out1>())
      .def("solve", &PyTick::solve, "mass_matrix"_a, "nonlinear_effects"_a, "tool_force"_a,
           "tool_jacobian"_a, "tool_bias"_a, "contact_jacobian"_a, "contact_bias"_a,
           "stance"_a, "swing_target"_a, "posture_acceleration"_a, "force_plan"_a.none(),
           "joint_lower"_a, "joint_upper"_a, "shortcuts"_a,
           "force_upper"_a.none() = nb::none(), "motion_jacobian"_a.none() = nb::none(),
           "motion_bias"_a.none() = nb::none())
      .def("reset", &PyTick::reset)
      .def_prop_ro("initializations", &PyTick::initializations)
      .def_prop_ro("cold_retries", &PyTick::cold_retries);
  nb::class_<PyRealizedForce>(m, "RealizedForce")
      .def(nb::init<const In2&, bool, const In1&, const In1&, double, const In1&, double, double,
                    double, int, bool, bool, bool, double>(),
           "selection"_a, "full_actuation"_a, "limit"_a, "saturation_level"_a,
           "regularization"_a, "weight"_a, "feasibility_tol"_a, "eps_abs"_a, "eps_rel"_a,
           "max_iter"_a, "check_duality_gap"_a, "warm_start"_a, "equality_initial_guess"_a,
           "eps_infeasible"_a)
      .def("solve", &PyRealizedForce::solve, "jacobian"_a, "force"_a, "q"_a, "v"_a,
           "tau_null"_a.none(), "force_map"_a.none(), "shortcuts"_a)
      .def("reset", &PyRealizedForce::reset)
      .def_prop_ro("initializations", &PyRealizedForce::initializations)
      .def_prop_ro("cold_retries", &PyRealizedForce::cold_retries);
  nb::class_<PyL1Kernel>(m, "L1Kernel")
      .def(nb::init<const In2&, const In2&, const In2&, const In2&, const In2&, const In2&,
                    const In2&, const In2&, int>(),
           "ad"_a, "bd"_a, "bd_applied"_a, "af"_a, "bf"_a, "cf"_a, "df"_a, "gamma"_a,
           "steps_per_adaptation"_a)
      .def("reset", &PyL1Kernel::reset, "x0"_a)
      .def("set_state", &PyL1Kernel::set_state, "x_hat"_a, "filter_state"_a)
      .def("compute", &PyL1Kernel::compute, "x"_a, "drive"_a)
      .def("commit", &PyL1Kernel::commit, "applied"_a.none())
      .def_prop_ro("x_hat", &PyL1Kernel::x_hat)
      .def_prop_ro("sigma", &PyL1Kernel::sigma)
      .def_prop_ro("filter_state", &PyL1Kernel::filter_state)
      .def_prop_ro("steps", &PyL1Kernel::steps);
  l1wbc::bind_gait_step(m);
#ifdef L1WBC_WITH_PINOCCHIO
  nb::class_<PyDynamicsPass>(m, "DynamicsPass")
      .def(nb::init<std::vector<int>, std::vector<int>, std::vector<double>, std::vector<double>,
                    std::vector<double>, std::vector<double>, std::vector<double>,
                    std::vector<int>, std::vector<double>, int, int>(),
           "kinds"_a, "parents"_a, "placements"_a, "axes"_a, "inertias"_a, "armature"_a,
           "gravity"_a, "frame_joints"_a, "frame_placements"_a, "nq"_a, "nv"_a)
      .def("kinematics", &PyDynamicsPass::kinematics, "q"_a, "v"_a)
      .def("dynamics", &PyDynamicsPass::dynamics, "q"_a, "v"_a)
      .def_prop_ro("nq", &PyDynamicsPass::nq)
      .def_prop_ro("nv", &PyDynamicsPass::nv)
      .def_prop_ro("frames", &PyDynamicsPass::frames);
  nb::class_<PyAllocateStep>(m, "AllocateStep")
      .def(nb::init<nb::object, nb::object, const In1&, double, double, bool, double, double,
                    const std::array<double, 9>&, const In1&, const In2&, const Ints&,
                    const Ints&, const In1&, const In1&, double, double, const In1&,
                    const In1&, double, int, bool, std::vector<std::tuple<Out1, int, Ints>>>(),
           "tick"_a, "dynamics_pass"_a, "q_nominal"_a, "posture_kp"_a, "posture_kd"_a,
           "trunk"_a, "trunk_kp"_a, "trunk_kd"_a, "trunk_path"_a, "start_translation"_a,
           "start_rotation"_a, "bound_q"_a, "bound_v"_a, "q_min"_a, "q_max"_a, "horizon"_a,
           "horizon_squared"_a, "effort_limit"_a, "saturation_level"_a, "feasibility_tol"_a,
           "contact_row"_a, "trunk_realized"_a, "targets"_a)
      .def("step", &PyAllocateStep::step, "q"_a, "v"_a, "force"_a, "tool_jacobian"_a,
           "tool_bias"_a, "frame_jacobians"_a, "frame_biases"_a, "shortcuts"_a,
           "stance"_a.none() = nb::none(), "swing_target"_a.none() = nb::none(),
           "trunk_acceleration"_a.none() = nb::none(), "force_plan"_a.none() = nb::none(),
           "force_upper"_a.none() = nb::none());
  m.def("trunk_pd", &trunk_pd, "q"_a, "v"_a, "path"_a,
        "start_translation"_a, "start_rotation"_a, "kp"_a, "kd"_a, "loop"_a.none());
  m.def("trunk_state", &trunk_state, "q"_a, "v"_a);
  m.def("trunk_acceleration", &trunk_acceleration, "q"_a, "v"_a, "a"_a);
  l1wbc::bind_contact_step(m);
#endif
}
