// See dynamics_pass.hpp (and model_builder.hpp, whose functions live here).
#include "dynamics_pass.hpp"
#include "model_builder.hpp"

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <stdexcept>
#include <string>

namespace l1wbc {

namespace {

pinocchio::JointModel joint(JointKind kind, const Eigen::Vector3d& axis) {
  using namespace pinocchio;
  switch (kind) {
    case JointKind::FreeFlyer: return JointModelFreeFlyer();
    case JointKind::RX: return JointModelRX();
    case JointKind::RY: return JointModelRY();
    case JointKind::RZ: return JointModelRZ();
    case JointKind::PX: return JointModelPX();
    case JointKind::PY: return JointModelPY();
    case JointKind::PZ: return JointModelPZ();
    case JointKind::RUBX: return JointModelRUBX();
    case JointKind::RUBY: return JointModelRUBY();
    case JointKind::RUBZ: return JointModelRUBZ();
    case JointKind::RevoluteUnaligned: return JointModelRevoluteUnaligned(axis);
    case JointKind::PrismaticUnaligned: return JointModelPrismaticUnaligned(axis);
    case JointKind::Spherical: return JointModelSpherical();
    case JointKind::Translation: return JointModelTranslation();
    case JointKind::Planar: return JointModelPlanar();
  }
  throw std::invalid_argument("unknown joint kind " + std::to_string(int(kind)));
}

}  // namespace

pinocchio::SE3 placement_at(const std::vector<double>& values, size_t i) {
  const double* p = values.data() + 12 * i;
  Eigen::Matrix3d rotation;
  rotation << p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8];
  return pinocchio::SE3(rotation, Eigen::Vector3d(p[9], p[10], p[11]));
}

pinocchio::Model build_model(const ModelSpec& s) {
  pinocchio::Model model;
  const size_t joints = s.kinds.size();
  if (s.parents.size() != joints || s.placements.size() != 12 * joints ||
      s.axes.size() != 3 * joints || s.inertias.size() != 10 * joints)
    throw std::invalid_argument("the model's joint arrays disagree in length");
  for (size_t i = 0; i < joints; ++i) {
    const Eigen::Vector3d axis(s.axes[3 * i], s.axes[3 * i + 1], s.axes[3 * i + 2]);
    const auto id = model.addJoint(pinocchio::JointIndex(s.parents[i]),
                                   joint(JointKind(s.kinds[i]), axis), placement_at(s.placements, i),
                                   "joint" + std::to_string(i + 1));
    const double* m = s.inertias.data() + 10 * i;
    Eigen::Matrix3d inertia;
    inertia << m[4], m[5], m[6], m[5], m[7], m[8], m[6], m[8], m[9];
    model.inertias[id] = pinocchio::Inertia(m[0], Eigen::Vector3d(m[1], m[2], m[3]),
                                            pinocchio::Symmetric3(inertia));
  }
  if (model.nq != s.nq || model.nv != s.nv || int(s.armature.size()) != model.nv)
    throw std::invalid_argument("the rebuilt model's nq/nv differ from the Python model's");
  model.armature = Eigen::Map<const Eigen::VectorXd>(s.armature.data(), model.nv);
  model.gravity.linear(s.gravity);
  model.gravity.angular().setZero();
  return model;
}

struct DynamicsPass::Impl {
  pinocchio::Model model;
  pinocchio::Data kinematics, dynamics;
  std::vector<pinocchio::JointIndex> frame_joints;
  std::vector<pinocchio::SE3> frame_placements;
  Eigen::VectorXd zero;
  pinocchio::Data::Matrix6x jacobian;

  explicit Impl(const ModelSpec& s) : model(build_model(s)) {
    const size_t frames = s.frame_joints.size();
    if (s.frame_placements.size() != 12 * frames)
      throw std::invalid_argument("DynamicsPass: the frame arrays disagree in length");
    for (size_t f = 0; f < frames; ++f) {
      if (s.frame_joints[f] < 0 || s.frame_joints[f] >= model.njoints)
        throw std::invalid_argument("DynamicsPass: a frame's joint is out of range");
      frame_joints.push_back(pinocchio::JointIndex(s.frame_joints[f]));
      frame_placements.push_back(placement_at(s.frame_placements, f));
    }
    kinematics = pinocchio::Data(model);
    dynamics = pinocchio::Data(model);
    zero = Eigen::VectorXd::Zero(model.nv);
    jacobian = pinocchio::Data::Matrix6x::Zero(6, model.nv);
  }
};

DynamicsPass::DynamicsPass(const ModelSpec& spec)
    : impl_(std::make_unique<Impl>(spec)),
      nq_(spec.nq), nv_(spec.nv), frames_(int(spec.frame_joints.size())) {}

DynamicsPass::~DynamicsPass() = default;

using RowMap =
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;

void DynamicsPass::kinematics(const double* q_data, const double* v_data, double* out) {
  Impl& p = *impl_;
  const Eigen::Map<const Eigen::VectorXd> q(q_data, nq_), v(v_data, nv_);
  const Eigen::Index nv = nv_, frames = frames_;
  double* positions = out;
  double* velocities = positions + 3 * frames;
  double* jacobians = velocities + 3 * frames;
  double* biases = jacobians + 3 * frames * nv;
  pinocchio::forwardKinematics(p.model, p.kinematics, q, v, p.zero);
  pinocchio::computeJointJacobians(p.model, p.kinematics);
  constexpr auto lwa = pinocchio::LOCAL_WORLD_ALIGNED;
  for (Eigen::Index f = 0; f < frames; ++f) {
    const auto joint = p.frame_joints[f];
    const pinocchio::SE3& placement = p.frame_placements[f];
    Eigen::Map<Eigen::Vector3d> position(positions + 3 * f), velocity(velocities + 3 * f),
        bias(biases + 3 * f);
    position = (p.kinematics.oMi[joint] * placement).translation();
    velocity = pinocchio::getFrameVelocity(p.model, p.kinematics, joint, placement, lwa).linear();
    p.jacobian.setZero();
    pinocchio::getFrameJacobian(p.model, p.kinematics, joint, placement, lwa, p.jacobian);
    RowMap jacobian(jacobians + 3 * f * nv, 3, nv);
    jacobian = p.jacobian.topRows<3>();
    bias = pinocchio::getFrameClassicalAcceleration(p.model, p.kinematics, joint, placement,
                                                    lwa).linear();
  }
}

void DynamicsPass::dynamics(const double* q_data, const double* v_data, double* out) {
  Impl& p = *impl_;
  const Eigen::Map<const Eigen::VectorXd> q(q_data, nq_), v(v_data, nv_);
  const Eigen::Index nv = nv_;
  // CRBA fills the upper half; the lower one is copied as Pinocchio's Python binding does
  pinocchio::crba(p.model, p.dynamics, q, pinocchio::Convention::LOCAL);
  p.dynamics.M.triangularView<Eigen::StrictlyLower>() =
      p.dynamics.M.transpose().triangularView<Eigen::StrictlyLower>();
  RowMap mass(out, nv, nv);
  mass = p.dynamics.M;
  Eigen::Map<Eigen::VectorXd> nonlinear(out + nv * nv, nv);
  nonlinear = pinocchio::nonLinearEffects(p.model, p.dynamics, q, v);
}

void DynamicsPass::difference(const double* q0, const double* q1, double* out) {
  const Eigen::Map<const Eigen::VectorXd> a(q0, nq_), b(q1, nq_);
  Eigen::Map<Eigen::VectorXd>(out, nv_) = pinocchio::difference(impl_->model, a, b);
}

}  // namespace l1wbc
