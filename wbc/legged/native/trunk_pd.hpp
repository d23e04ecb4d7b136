// The trunk PD of a trunk reference without sway (wbc/legged/trunk.py's
// TrunkTracker.acceleration with TrunkSway.still), compiled: one call a tick instead of a dozen small numpy ones.
#pragma once

namespace l1wbc {

/// The trunk rows (6) of the posture reference, base frame [m/s^2, rad/s^2], towards the
/// reference of a trunk path (path9 = x, y [m], vx, vy [m/s], ax, ay [m/s^2] in the world,
/// psi [rad], psi rate [rad/s], psi acceleration [rad/s^2]: the path's turn since the start):
///   p_ref = (x, y, z_start), v_ref = (vx, vy, 0), a_ref = (ax, ay, 0),
///   R_ref = Rz(psi) R_start, w_ref = (0, 0, psi rate), dw_ref = (0, 0, psi acceleration);
///   acc_world = kp (p_ref - p) + kd (v_ref - R v_lin) + a_ref;
///   a_lin = R^T acc_world - omega x v_lin;
///   a_ang = kp log3(R^T R_ref) + kd (R^T w_ref - omega) + R^T dw_ref.
/// With a trunk L1 loop (loop != nullptr: its (z, roll, pitch) accelerations),
/// acc_world[2] = loop[0] and a_ang[0:2] = loop[1:3].
/// q7: (x, y, z, qx, qy, qz, qw) of the free flyer; v6: its (linear, angular) velocity in
/// the base frame; start_rotation: 9 values, row-major.
void trunk_pd(const double* q7, const double* v6, const double* path9,
              const double* start_translation, const double* start_rotation, double kp,
              double kd, const double* loop, double* out);

/// wbc/legged/trunk.py's trunk_state: [z, zdot, roll, omega_x, pitch, omega_y] (world
/// height and vertical speed, Pinocchio's roll-pitch-yaw of R, and R omega in the heading
/// frame: Rz(yaw)^T R omega).
void trunk_state(const double* q7, const double* v6, double* out);

/// wbc/legged/trunk.py's trunk_acceleration for the generalized accelerations a6 of the
/// free flyer: [(R (a_lin + omega x v_lin))_z, a_ang_x, a_ang_y].
void trunk_acceleration(const double* q7, const double* v6, const double* a6, double* out);

}  // namespace l1wbc
