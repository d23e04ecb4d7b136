// See gait_step.hpp. Each expression is written as its Python counterpart evaluates it
// (left to right, pow for **, Python's float modulo), so the two agree bit for bit.
#include "gait_step.hpp"

#include <cmath>
#include <limits>

namespace l1wbc {
namespace {

// CPython's float %: fmod, moved to the divisor's sign.
double python_mod(double x, double w) {
  double mod = std::fmod(x, w);
  if (mod != 0.0) {
    if ((w < 0.0) != (mod < 0.0)) mod += w;
  } else {
    mod = std::copysign(0.0, w);
  }
  return mod;
}

// Python's max(a, b) and min(a, b) of two floats: the first unless the second is greater
// (smaller), signed zeros and all.
double python_max(double a, double b) { return b > a ? b : a; }
double python_min(double a, double b) { return b < a ? b : a; }

}  // namespace

int gait_step(int n, double t, double clock, double period, const double* offsets,
              double duty, const bool* early, const bool* previous, const double* positions,
              const double* velocities, const double* ground, const SwingRow* swings,
              double kp, double kd, double progress, double height, bool* stance,
              bool* early_out, bool* landed, double* targets) {
  // Stepper._stance_at: Gait.phases, then the early landings
  const double base = clock / period;
  int early_landings = 0;
  for (int i = 0; i < n; ++i) {
    const double phase = python_mod(base + offsets[i], 1.0);
    const bool down = duty >= 1.0 ? true : phase < duty;
    early_out[i] = early[i];
    if (down) {
      early_out[i] = false;  // the schedule has caught up
    } else if (!early_out[i] && (phase - duty) / (1.0 - duty) >= progress &&
               positions[3 * i + 2] <= ground[i] + height) {
      early_out[i] = true;
      ++early_landings;
    }
    stance[i] = down || early_out[i];
  }
  // Stepper.update: touchdowns; a lift-off is an event
  for (int i = 0; i < n; ++i) {
    if (previous[i] && !stance[i]) return -1;
    landed[i] = stance[i] && !previous[i];
  }
  // SwingTrajectory._profile and .target per swing foot
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int i = 0; i < n; ++i) {
    double* out = targets + 3 * i;
    if (stance[i]) {
      out[0] = out[1] = out[2] = nan;
      continue;
    }
    const SwingRow& w = swings[i];
    if (std::isnan(w.lift_off)) return -1;  // swinging from the first tick: Python starts it
    const double d = w.duration;
    const double s = python_min(python_max((t - w.lift_off) / d, 0.0), 1.0);
    const double r = 1.0 - s;
    const double blend = std::pow(s, 3.0) * (10.0 - 15.0 * s + 6.0 * s * s);
    const double bump = 64.0 * std::pow(s, 3.0) * std::pow(r, 3.0);
    const double blend_v = 30.0 * s * s * r * r / d;
    const double bump_v = 192.0 * s * s * r * r * (1.0 - 2.0 * s) / d;
    const double blend_a = 60.0 * s * r * (1.0 - 2.0 * s) / (d * d);
    const double bump_a = 384.0 * s * r * (1.0 - 5.0 * s + 5.0 * s * s) / (d * d);
    const double up[3] = {0.0, 0.0, w.height};
    for (int j = 0; j < 3; ++j) {
      const double p_ref = blend * w.travel[j] + bump * up[j] + w.start[j];
      const double v_ref = blend_v * w.travel[j] + bump_v * up[j];
      const double a_ref = blend_a * w.travel[j] + bump_a * up[j];
      out[j] = a_ref + kp * (p_ref - positions[3 * i + j]) +
               kd * (v_ref - velocities[3 * i + j]);
    }
  }
  return early_landings;
}

}  // namespace l1wbc
