// One compiled Pinocchio pass of a robot model: the kinematics of a few frames and the
// joint-space dynamics at one (q, v), written into one buffer.
//
// The model is rebuilt joint by joint from the Python model's own numbers (robots/
// compiled_pass.py): joint kinds, parents, placements, axes, link inertias, armature and
// gravity. Pinocchio is used header-only (here and in contact_step.cpp, the only translation
// units that include its algorithms), so the extension does not link the pin wheel's
// libraries.
#pragma once

#include <Eigen/Core>

#include <memory>
#include <vector>

namespace l1wbc {

/// The joints Python may hand over (robots/compiled_pass.py's JOINT_KINDS, same order).
enum class JointKind : int {
  FreeFlyer = 0, RX, RY, RZ, PX, PY, PZ, RUBX, RUBY, RUBZ, RevoluteUnaligned,
  PrismaticUnaligned, Spherical, Translation, Planar
};

/// A robot model as plain arrays (joint 0, the universe, excluded; row-major matrices).
struct ModelSpec {
  std::vector<int> kinds;        // JointKind per joint
  std::vector<int> parents;      // parent joint index (0: the universe)
  std::vector<double> placements;  // 12 per joint: rotation (row-major), translation
  std::vector<double> axes;        // 3 per joint (the unaligned joints' axis)
  std::vector<double> inertias;    // 10 per joint: mass, lever (3), I (xx, xy, xz, yy, yz, zz)
  std::vector<double> armature;    // nv
  Eigen::Vector3d gravity;         // linear gravity [m/s^2]
  std::vector<int> frame_joints;   // each requested frame's parent joint
  std::vector<double> frame_placements;  // 12 per frame, as the joints'
  int nq = 0, nv = 0;              // what the Python model says (checked)
};

/// kinematics(): FK(q, v, a = 0), the joint Jacobians, then per frame (LOCAL_WORLD_ALIGNED)
/// the origin's position, velocity, linear Jacobian and classical bias acceleration Jdot v,
/// as robots.kinematics.Kinematics computes them. dynamics(): CRBA (symmetric) and the
/// nonlinear effects h(q, v) on a second data, as Robot.mass_matrix and
/// Robot.nonlinear_effects compute them.
class DynamicsPass {
 public:
  explicit DynamicsPass(const ModelSpec& spec);
  ~DynamicsPass();
  DynamicsPass(const DynamicsPass&) = delete;
  DynamicsPass& operator=(const DynamicsPass&) = delete;

  int nq() const { return nq_; }
  int nv() const { return nv_; }
  int frames() const { return frames_; }
  /// Doubles kinematics() writes: the frames' positions (3 each), their origins'
  /// velocities (3 each), their linear Jacobians stacked (3 rows each, row-major), their
  /// biases (3 each).
  size_t kinematics_size() const { return size_t(frames_) * (9 + 3 * nv_); }
  void kinematics(const double* q, const double* v, double* out);
  /// Doubles dynamics() writes: M (nv x nv, row-major), then h (nv).
  size_t dynamics_size() const { return size_t(nv_) * nv_ + nv_; }
  void dynamics(const double* q, const double* v, double* out);
  /// pinocchio::difference(q0, q1): the velocity (nv) that integrates q0 to q1 in unit time.
  void difference(const double* q0, const double* q1, double* out);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int nq_, nv_, frames_;
};

}  // namespace l1wbc
