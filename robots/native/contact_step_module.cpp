// Python binding of the compiled contact-plant step: _l1wbc_tick.ContactStep (wrapped by
// robots/compiled_contact.py). Registered by wbc/wholebody/native/module.cpp.
#include "contact_step_module.hpp"

#include <algorithm>
#include <memory>

#include <nanobind/stl/optional.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "contact_step.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using In1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

class PyContactStep {
 public:
  PyContactStep(std::vector<int> kinds, std::vector<int> parents, std::vector<double> placements,
                std::vector<double> axes, std::vector<double> inertias,
                std::vector<double> armature, std::vector<double> gravity, int nq, int nv,
                std::vector<int> joints, std::vector<double> offsets, double mu,
                double foot_radius, double timestep, double baumgarte, double tolerance)
      : step_(l1wbc::model_spec(std::move(kinds), std::move(parents), std::move(placements),
                                std::move(axes), std::move(inertias), std::move(armature),
                                gravity, nq, nv),
              [&] {
                l1wbc::ContactSpec c;
                c.joints = std::move(joints);
                c.offsets = std::move(offsets);
                c.mu = mu;
                c.foot_radius = foot_radius;
                c.timestep = timestep;
                c.baumgarte = baumgarte;
                c.tolerance = tolerance;
                return c;
              }()) {}

  /// One step: (one fresh buffer [q_next, v_next, impulse, points, tangent], converged,
  /// iterations); see ContactStep::substep.
  std::tuple<nb::object, bool, int> substep(const In1& q, const In1& v, const In1& tau,
                                            std::optional<In1> push, const In1& impulse) {
    check(q, v, tau, push, impulse);
    return run(impulse, [&](double* out, size_t nq, size_t nv, size_t n) {
      return step_.substep(q.data(), v.data(), tau.data(), push ? push->data() : nullptr,
                           out, out + nq, out + nq + nv, out + nq + nv + 3 * n,
                           out + nq + nv + 6 * n);
    });
  }

  /// The foot spheres' centres (n, 3) at q (a fresh array); see ContactStep::centres.
  nb::object centres(const In1& q) {
    if (q.shape(0) != size_t(step_.nq()))
      throw nb::value_error("ContactStep.centres: q has the wrong size");
    const size_t n = size_t(step_.contacts());
    std::unique_ptr<double[]> buffer(new double[3 * n]);
    step_.centres(q.data(), buffer.get());
    nb::capsule owner(buffer.get(), [](void* p) noexcept { delete[] static_cast<double*>(p); });
    double* data = buffer.release();  // the capsule owns it now
    return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<2>>(data, {n, 3}, owner));
  }

  /// As substep, on a shaped ground after centres(q); see ContactStep::substep_on_ground.
  std::tuple<nb::object, bool, int> substep_on_ground(const In1& q, const In1& v,
                                                      const In1& tau, std::optional<In1> push,
                                                      const In1& impulse, const In1& frames,
                                                      const In1& nearest,
                                                      const In1& distance) {
    check(q, v, tau, push, impulse);
    const size_t n = size_t(step_.contacts());
    if (frames.shape(0) != 9 * n || nearest.shape(0) != 3 * n || distance.shape(0) != n)
      throw nb::value_error("ContactStep.substep_on_ground: frames, nearest or distance has "
                            "the wrong size");
    return run(impulse, [&](double* out, size_t nq, size_t nv, size_t m) {
      return step_.substep_on_ground(q.data(), v.data(), tau.data(),
                                     push ? push->data() : nullptr, frames.data(),
                                     nearest.data(), distance.data(), out, out + nq,
                                     out + nq + nv, out + nq + nv + 3 * m,
                                     out + nq + nv + 6 * m);
    });
  }

  int nq() const { return step_.nq(); }
  int nv() const { return step_.nv(); }
  int contacts() const { return step_.contacts(); }

 private:
  void check(const In1& q, const In1& v, const In1& tau, const std::optional<In1>& push,
             const In1& impulse) const {
    const size_t nq = size_t(step_.nq()), nv = size_t(step_.nv()),
                 n = size_t(step_.contacts());
    if (q.shape(0) != nq || v.shape(0) != nv || tau.shape(0) != nv ||
        impulse.shape(0) != 3 * n || (push && push->shape(0) != 3))
      throw nb::value_error("ContactStep: q, v, tau, push or impulse has the wrong size");
  }

  /// The step ``body`` writes into one fresh buffer (the impulses' warm start copied in).
  template <typename Body>
  std::tuple<nb::object, bool, int> run(const In1& impulse, Body body) {
    const size_t nq = size_t(step_.nq()), nv = size_t(step_.nv()),
                 n = size_t(step_.contacts());
    const size_t total = nq + nv + 8 * n;
    std::unique_ptr<double[]> buffer(new double[total]);
    double* out = buffer.get();
    std::copy(impulse.data(), impulse.data() + 3 * n, out + nq + nv);
    // the GIL stays held: the step writes its own pinocchio::Data (a few tens of us)
    const l1wbc::SubstepReport report = body(out, nq, nv, n);
    nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    double* data = buffer.release();  // the capsule owns it now
    nb::object array =
        nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(data, {total}, owner));
    return {array, report.converged, report.iterations};
  }

  l1wbc::ContactStep step_;
};

}  // namespace

namespace l1wbc {

ModelSpec model_spec(std::vector<int> kinds, std::vector<int> parents,
                     std::vector<double> placements, std::vector<double> axes,
                     std::vector<double> inertias, std::vector<double> armature,
                     const std::vector<double>& gravity, int nq, int nv) {
  if (gravity.size() != 3) throw nb::value_error("gravity: 3 values");
  ModelSpec s;
  s.kinds = std::move(kinds);
  s.parents = std::move(parents);
  s.placements = std::move(placements);
  s.axes = std::move(axes);
  s.inertias = std::move(inertias);
  s.armature = std::move(armature);
  s.gravity = Eigen::Vector3d(gravity[0], gravity[1], gravity[2]);
  s.nq = nq;
  s.nv = nv;
  return s;
}

void bind_contact_step(nb::module_& m) {
  nb::class_<PyContactStep>(m, "ContactStep")
      .def(nb::init<std::vector<int>, std::vector<int>, std::vector<double>, std::vector<double>,
                    std::vector<double>, std::vector<double>, std::vector<double>, int, int,
                    std::vector<int>, std::vector<double>, double, double, double, double,
                    double>(),
           "kinds"_a, "parents"_a, "placements"_a, "axes"_a, "inertias"_a, "armature"_a,
           "gravity"_a, "nq"_a, "nv"_a, "joints"_a, "offsets"_a, "mu"_a, "foot_radius"_a,
           "timestep"_a, "baumgarte"_a, "tolerance"_a)
      .def("substep", &PyContactStep::substep, "q"_a, "v"_a, "tau"_a, "push"_a.none(),
           "impulse"_a)
      .def("centres", &PyContactStep::centres, "q"_a)
      .def("substep_on_ground", &PyContactStep::substep_on_ground, "q"_a, "v"_a, "tau"_a,
           "push"_a.none(), "impulse"_a, "frames"_a, "nearest"_a, "distance"_a)
      .def_prop_ro("nq", &PyContactStep::nq)
      .def_prop_ro("nv", &PyContactStep::nv)
      .def_prop_ro("contacts", &PyContactStep::contacts);
}

}  // namespace l1wbc
