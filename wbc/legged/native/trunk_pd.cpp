// See trunk_pd.hpp. Pinocchio's log3 (header-only, spatial algebra only).
#include "trunk_pd.hpp"

#include <cmath>

#include <pinocchio/math.hpp>
#include <pinocchio/spatial.hpp>

namespace l1wbc {

namespace {

Eigen::Matrix3d rotation_of(const double* q7) {
  const Eigen::Quaterniond quaternion(q7[6], q7[3], q7[4], q7[5]);  // (w, x, y, z)
  return quaternion.toRotationMatrix();
}

}  // namespace

void trunk_state(const double* q7, const double* v6, double* out) {
  const Eigen::Matrix3d rotation = rotation_of(q7);
  const Eigen::Map<const Eigen::Vector3d> v_lin(v6), omega(v6 + 3);
  const Eigen::Vector3d velocity = rotation * v_lin, rates = rotation * omega;
  const Eigen::Vector3d rpy = pinocchio::rpy::matrixToRpy(rotation);
  const double c = std::cos(rpy[2]), s = std::sin(rpy[2]);
  out[0] = q7[2];
  out[1] = velocity[2];
  out[2] = rpy[0];
  out[3] = c * rates[0] + s * rates[1];  // Rz(yaw)^T rates: the heading frame's
  out[4] = rpy[1];
  out[5] = -s * rates[0] + c * rates[1];
}

void trunk_acceleration(const double* q7, const double* v6, const double* a6, double* out) {
  const Eigen::Matrix3d rotation = rotation_of(q7);
  const Eigen::Map<const Eigen::Vector3d> v_lin(v6), omega(v6 + 3), a_lin(a6);
  const Eigen::Vector3d classical = a_lin + omega.cross(v_lin);
  out[0] = rotation.row(2).dot(classical);
  out[1] = a6[3];
  out[2] = a6[4];
}

void trunk_pd(const double* q7, const double* v6, const double* path9,
              const double* start_translation, const double* start_rotation, double kp,
              double kd, const double* loop, double* out) {
  using Eigen::Vector3d;
  const Eigen::Matrix3d rotation = rotation_of(q7);
  const Eigen::Map<const Vector3d> position(q7), v_lin(v6), omega(v6 + 3);
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> start_rot(start_rotation);
  const Vector3d p_ref(path9[0], path9[1], start_translation[2]);
  const Vector3d v_ref(path9[2], path9[3], 0.0), a_ref(path9[4], path9[5], 0.0);
  Eigen::Matrix3d rot_ref = start_rot;
  if (path9[6] != 0.0) {  // turned by psi about the world vertical
    const double c = std::cos(path9[6]), s = std::sin(path9[6]);
    Eigen::Matrix3d rz;
    rz << c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0;
    rot_ref = rz * start_rot;
  }
  const Vector3d w_ref(0.0, 0.0, path9[7]), dw_ref(0.0, 0.0, path9[8]);
  Vector3d acc_world = kp * (p_ref - position) + kd * (v_ref - rotation * v_lin) + a_ref;
  Vector3d angular = kp * pinocchio::log3(Eigen::Matrix3d(rotation.transpose() * rot_ref)) +
                     kd * (rotation.transpose() * w_ref - omega) +
                     rotation.transpose() * dw_ref;
  if (loop != nullptr) {
    acc_world[2] = loop[0];
    angular[0] = loop[1];
    angular[1] = loop[2];
  }
  const Vector3d linear = rotation.transpose() * acc_world - omega.cross(v_lin);
  for (int i = 0; i < 3; ++i) {
    out[i] = linear[i];
    out[3 + i] = angular[i];
  }
}

}  // namespace l1wbc
