// The gait's per-tick step between events (wbc/legged/stepping.py's Stepper.update on flat
// ground, a gait running, no switch under way, no foot lifting off): the schedule's stance
// with early landings, and each swing foot's desired acceleration along its swing
// trajectory (wbc/legged/gait.py's SwingTrajectory.target), the same formulas in the same
// order as the Python floats. A tick with an event (a foot lifts off, or swings without a
// trajectory) is left to the Python stepper, and nothing is written to its state.
#pragma once

namespace l1wbc {

/// One foot's swing trajectory: start (3) [m], travel = end - start (3) [m], step height
/// [m], duration [s], lift-off time [s] (NaN: no trajectory).
struct SwingRow {
  double start[3], travel[3], height, duration, lift_off;
};

/// Returns the early landings of this tick (>= 0), or -1: an event (nothing written but
/// stance and early, which the caller then discards).
///   clock = t - origin [s] (>= 0), period [s], offsets (n) and duty: the schedule;
///   early (n): the feet that landed early, previous (n): last tick's stance;
///   positions, velocities (n, 3) row-major [m, m/s]: the feet's frames in the world;
///   ground (n) [m]: each foot frame's standing height; swings (n);
///   kp, kd: the swing PD; progress, height: TOUCHDOWN_PROGRESS, TOUCHDOWN_HEIGHT_M.
/// Writes stance (n), early_out (n), landed (n: down now, not before) and targets (n, 3):
/// the swing feet's desired accelerations [m/s^2, world], NaN rows for stance feet.
int gait_step(int n, double t, double clock, double period, const double* offsets,
              double duty, const bool* early, const bool* previous, const double* positions,
              const double* velocities, const double* ground, const SwingRow* swings,
              double kp, double kd, double progress, double height, bool* stance,
              bool* early_out, bool* landed, double* targets);

}  // namespace l1wbc
