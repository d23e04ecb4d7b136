// Python binding of the gait's per-tick step: _l1wbc_tick.GaitStep, one per Stepper. It
// owns the stepper's early-landing flags and its feet's swing rows (numpy views that the
// Python stepper reads and writes too), so that the compiled and the Python step share one
// state; a tick with an event is the Python stepper's.
#include "gait_step_module.hpp"

#include <limits>
#include <memory>
#include <stdexcept>
#include <vector>

#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include "gait_step.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using In1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Bools = nb::ndarray<const bool, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

class PyGaitStep {
 public:
  // n feet, whose frames are the kinematics pass's rows first_row.. first_row + n - 1;
  // ground: each foot frame's standing height [m]
  PyGaitStep(int n, int first_row, std::vector<double> ground, double kp, double kd,
             double progress, double height)
      : n_(n), first_row_(first_row), ground_(std::move(ground)), kp_(kp), kd_(kd),
        progress_(progress), height_(height), swings_(size_t(n)),
        early_(new bool[n > 0 ? n : 1]()), scratch_(new bool[n > 0 ? n : 1]()) {
    if (n <= 0 || first_row < 0 || ground_.size() != size_t(n))
      throw nb::value_error("GaitStep: n feet, a first row >= 0 and n ground heights");
    for (auto& row : swings_) {
      for (double& x : row.start) x = 0.0;
      for (double& x : row.travel) x = 0.0;
      row.height = row.duration = 0.0;
      row.lift_off = std::numeric_limits<double>::quiet_NaN();
    }
  }

  // (n, 9) rows: start (3), travel (3), step height, duration, lift-off time (NaN: none)
  nb::ndarray<nb::numpy, double, nb::ndim<2>> swings(nb::handle self) {
    return nb::ndarray<nb::numpy, double, nb::ndim<2>>(
        reinterpret_cast<double*>(swings_.data()), {size_t(n_), size_t(9)}, self);
  }

  nb::ndarray<nb::numpy, bool, nb::ndim<1>> early(nb::handle self) {
    return nb::ndarray<nb::numpy, bool, nb::ndim<1>>(early_.get(), {size_t(n_)}, self);
  }

  // None on an event; else (stance (n) bool, targets (n, 3), early landings, the feet that
  // landed as a bit mask), the early flags committed
  nb::object step(double t, double clock, double period, const In1& offsets, double duty,
                  const Bools& previous, const In2& positions, const In2& velocities) {
    const size_t n = size_t(n_), rows = size_t(first_row_) + n;
    if (offsets.shape(0) != n || previous.shape(0) != n || positions.shape(0) < rows ||
        positions.shape(1) != 3 || velocities.shape(0) < rows || velocities.shape(1) != 3)
      throw nb::value_error("GaitStep.step: offsets, previous, positions or velocities "
                            "disagree with the feet");
    auto* stance = new bool[2 * n];
    auto* targets = new double[3 * n];
    bool* landed = stance + n;
    const int landings = l1wbc::gait_step(
        n_, t, clock, period, offsets.data(), duty, early_.get(), previous.data(),
        positions.data() + 3 * first_row_, velocities.data() + 3 * first_row_,
        ground_.data(), swings_.data(), kp_, kd_, progress_, height_, stance, scratch_.get(),
        landed, targets);
    if (landings < 0) {
      delete[] stance;
      delete[] targets;
      return nb::none();
    }
    long mask = 0;
    for (size_t i = 0; i < n; ++i) {
      early_[i] = scratch_[i];
      if (landed[i]) mask |= 1L << i;
    }
    nb::capsule stance_owner(stance, [](void* p) noexcept { delete[] static_cast<bool*>(p); });
    nb::capsule targets_owner(targets,
                              [](void* p) noexcept { delete[] static_cast<double*>(p); });
    return nb::make_tuple(
        nb::ndarray<nb::numpy, bool, nb::ndim<1>>(stance, {n}, stance_owner),
        nb::ndarray<nb::numpy, double, nb::ndim<2>>(targets, {n, size_t(3)}, targets_owner),
        landings, mask);
  }

 private:
  int n_, first_row_;
  std::vector<double> ground_;
  double kp_, kd_, progress_, height_;
  std::vector<l1wbc::SwingRow> swings_;
  std::unique_ptr<bool[]> early_, scratch_;
};

}  // namespace

namespace l1wbc {

void bind_gait_step(nb::module_& m) {
  static_assert(sizeof(SwingRow) == 9 * sizeof(double), "SwingRow is 9 packed doubles");
  nb::class_<PyGaitStep>(m, "GaitStep")
      .def(nb::init<int, int, std::vector<double>, double, double, double, double>(), "n"_a,
           "first_row"_a, "ground"_a, "kp"_a, "kd"_a, "progress"_a, "height"_a)
      .def_prop_ro("swings", [](nb::handle self) {
        return nb::cast<PyGaitStep&>(self).swings(self);
      })
      .def_prop_ro("early", [](nb::handle self) {
        return nb::cast<PyGaitStep&>(self).early(self);
      })
      .def("step", &PyGaitStep::step, "t"_a, "clock"_a, "period"_a, "offsets"_a, "duty"_a,
           "previous"_a, "positions"_a, "velocities"_a);
}

}  // namespace l1wbc
