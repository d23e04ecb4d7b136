// The trunk PD of a still trunk reference (wbc/legged/trunk.py's TrunkTracker.acceleration
// with TrunkSway.still), compiled: one call a tick instead of a dozen small numpy ones.
#pragma once

namespace l1wbc {

/// The trunk rows (6) of the posture reference, base frame [m/s^2, rad/s^2]:
///   acc_world = kp (p_ref - p) + kd (v_ref - R v_lin),  p_ref = start + (drift, 0, 0),
///   v_ref = (drift_rate, 0, 0);
///   a_lin = R^T acc_world - omega x v_lin;  a_ang = kp log3(R^T R_start) - kd omega.
/// With a trunk L1 loop (loop != nullptr: its (z, roll, pitch) accelerations),
/// acc_world[2] = loop[0] and a_ang[0:2] = loop[1:3].
/// q7: (x, y, z, qx, qy, qz, qw) of the free flyer; v6: its (linear, angular) velocity in
/// the base frame; start_rotation: 9 values, row-major.
void trunk_pd(const double* q7, const double* v6, double drift, double drift_rate,
              const double* start_translation, const double* start_rotation, double kp,
              double kd, const double* loop, double* out);

/// wbc/legged/trunk.py's trunk_state: [z, zdot, roll, world omega_x, pitch, world omega_y]
/// (world height and vertical speed, Pinocchio's roll-pitch-yaw of R, R omega).
void trunk_state(const double* q7, const double* v6, double* out);

/// wbc/legged/trunk.py's trunk_acceleration for the generalized accelerations a6 of the
/// free flyer: [(R (a_lin + omega x v_lin))_z, a_ang_x, a_ang_y].
void trunk_acceleration(const double* q7, const double* v6, const double* a6, double* out);

}  // namespace l1wbc
