// See contact_step.hpp. Pinocchio's own algorithms, compiled header-only, in the order
// robots/contact_plant.py's ContactPlant._substep calls them through the Python binding.
#include "contact_step.hpp"
#include "model_builder.hpp"

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/constraints.hpp>
#include <pinocchio/algorithm/constraint-cholesky.hpp>
#include <pinocchio/algorithm/solvers/admm-solver.hpp>

#include <algorithm>
#include <memory>
#include <stdexcept>

namespace l1wbc {

namespace pin = pinocchio;

struct ContactStep::Impl {
  using ConstraintModel = pin::ConstraintModel;
  using ConstraintData = pin::ConstraintData;
  pin::Model model;
  pin::Data data;
  std::vector<ConstraintModel, Eigen::aligned_allocator<ConstraintModel>> cmodels;
  std::vector<ConstraintData, Eigen::aligned_allocator<ConstraintData>> cdatas;
  std::vector<pin::JointIndex> joints;
  std::vector<Eigen::Vector3d> offsets;
  // built in place: its copy assignment leaves its matrix views on the old storage
  std::unique_ptr<pin::ConstraintCholeskyDecomposition> cholesky;
  pin::ADMMConstraintSolver solver;
  pin::ADMMSolverSettings settings;
  pin::ADMMSolverResult result;
  PINOCCHIO_ALIGNED_STD_VECTOR(pin::Force) fext;
  Eigen::MatrixXd jacobian;
  Eigen::VectorXd gap, g, v_free, tau_c, sigma, impulse;
  Eigen::VectorXd centres_q;  // the configuration centres() last ran CRBA at
  double h, radius, baumgarte;

  Impl(const ModelSpec& s, const ContactSpec& c)
      : model(build_model(s)), data(model), solver(3 * c.joints.size()),
        fext(size_t(model.njoints), pin::Force::Zero()), h(c.timestep),
        radius(c.foot_radius), baumgarte(c.baumgarte) {
    const size_t n = c.joints.size();
    if (c.offsets.size() != 3 * n)
      throw std::invalid_argument("ContactStep: offsets need 3 numbers per contact");
    if (!(h > 0.0)) throw std::invalid_argument("ContactStep: timestep must be > 0");
    if (s.kinds.empty() || s.kinds[0] != int(JointKind::FreeFlyer) || s.parents[0] != 0)
      throw std::invalid_argument("ContactStep: the model's root joint must be a free flyer");
    for (size_t i = 0; i < n; ++i) {
      if (c.joints[i] <= 0 || c.joints[i] >= model.njoints)
        throw std::invalid_argument("ContactStep: a contact's joint is out of range");
      joints.push_back(pin::JointIndex(c.joints[i]));
      offsets.emplace_back(c.offsets[3 * i], c.offsets[3 * i + 1], c.offsets[3 * i + 2]);
      // joint1 = the universe (the ground), joint2 = the foot's joint, as the Python plant
      pin::PointContactConstraintModel point(model, 0, pin::SE3::Identity(), joints.back(),
                                             pin::SE3::Identity());
      point.setFriction(c.mu);
      cmodels.emplace_back(point);
    }
    for (const auto& cm : cmodels) cdatas.push_back(cm.createData());
    cholesky = std::make_unique<pin::ConstraintCholeskyDecomposition>(model, data, cmodels,
                                                                      cdatas);
    settings.absolute_feasibility_tol = settings.relative_feasibility_tol = c.tolerance;
    settings.absolute_complementarity_tol = settings.relative_complementarity_tol = c.tolerance;
    settings.solve_ncp = true;
    jacobian = Eigen::MatrixXd::Zero(3 * Eigen::Index(n), model.nv);
    gap.resize(Eigen::Index(n));
  }

  pin::PointContactConstraintModel& point(size_t i) {
    return boost::get<pin::PointContactConstraintModel>(cmodels[i].toVariant());
  }
};

ContactStep::ContactStep(const ModelSpec& model, const ContactSpec& contacts)
    : impl_(std::make_unique<Impl>(model, contacts)),
      nq_(model.nq), nv_(model.nv), contacts_(int(contacts.joints.size())) {}

ContactStep::~ContactStep() = default;

namespace {

using ConstVector3 = Eigen::Map<const Eigen::Vector3d>;

}  // namespace

SubstepReport ContactStep::substep(const double* q_data, const double* v_data,
                                   const double* tau_data, const double* push,
                                   double* q_next_data, double* v_next_data,
                                   double* impulse_data, double* points_data,
                                   double* tangent_data) {
  Impl& p = *impl_;
  const Eigen::Map<const Eigen::VectorXd> q(q_data, nq_);
  pin::crba(p.model, p.data, q, pin::Convention::WORLD);  // M(q) and data.oMi
  for (int i = 0; i < contacts_; ++i) {
    const pin::SE3& oMj = p.data.oMi[p.joints[size_t(i)]];
    const Eigen::Matrix3d& rotation = oMj.rotation();
    // the lowest point of the foot sphere, in the joint's frame: rot^T (-r e_z)
    const Eigen::Vector3d local = p.offsets[size_t(i)] - p.radius * rotation.row(2).transpose();
    p.point(size_t(i)).joint2_placement.translation(local);
    Eigen::Map<Eigen::Vector3d> point(points_data + 3 * i);
    point = oMj.translation() + rotation * local;
    p.gap[i] = point.z();
  }
  return solve(q_data, v_data, tau_data, push, q_next_data, v_next_data, impulse_data,
               tangent_data);
}

void ContactStep::centres(const double* q_data, double* centres_data) {
  Impl& p = *impl_;
  const Eigen::Map<const Eigen::VectorXd> q(q_data, nq_);
  pin::crba(p.model, p.data, q, pin::Convention::WORLD);  // M(q) and data.oMi
  p.centres_q = q;
  for (int i = 0; i < contacts_; ++i) {
    const pin::SE3& oMj = p.data.oMi[p.joints[size_t(i)]];
    Eigen::Map<Eigen::Vector3d>(centres_data + 3 * i) =
        oMj.translation() + oMj.rotation() * p.offsets[size_t(i)];
  }
}

SubstepReport ContactStep::substep_on_ground(const double* q_data, const double* v_data,
                                             const double* tau_data, const double* push,
                                             const double* frames_data,
                                             const double* nearest_data,
                                             const double* distance_data, double* q_next_data,
                                             double* v_next_data, double* impulse_data,
                                             double* points_data, double* tangent_data) {
  Impl& p = *impl_;
  using RowMatrix3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
  // data.oMi and M are centres()'s: the same configuration, bit for bit, or nothing
  if (p.centres_q.size() != nq_ ||
      !std::equal(q_data, q_data + nq_, p.centres_q.data()))
    throw std::invalid_argument("ContactStep.substep_on_ground: q is not the configuration "
                                "of the last centres() call");
  for (int i = 0; i < contacts_; ++i) {
    const pin::SE3& oMj = p.data.oMi[p.joints[size_t(i)]];  // from centres(q)
    const Eigen::Matrix3d frame = Eigen::Map<const RowMatrix3>(frames_data + 9 * i);
    const Eigen::Vector3d normal = frame.col(2);
    const Eigen::Vector3d centre = oMj.translation() + oMj.rotation() * p.offsets[size_t(i)];
    pin::PointContactConstraintModel& point = p.point(size_t(i));
    point.joint1_placement = pin::SE3(frame, ConstVector3(nearest_data + 3 * i));
    point.joint2_placement.translation(p.offsets[size_t(i)] -
                                       p.radius * (oMj.rotation().transpose() * normal));
    Eigen::Map<Eigen::Vector3d>(points_data + 3 * i) = centre - p.radius * normal;
    p.gap[i] = distance_data[i] - p.radius;
  }
  return solve(q_data, v_data, tau_data, push, q_next_data, v_next_data, impulse_data,
               tangent_data);
}

SubstepReport ContactStep::solve(const double* q_data, const double* v_data,
                                 const double* tau_data, const double* push,
                                 double* q_next_data, double* v_next_data,
                                 double* impulse_data, double* tangent_data) {
  // after crba (data.oMi, M) and the constraints' placement: as ContactPlant._substep
  Impl& p = *impl_;
  const pin::Model& model = p.model;
  pin::Data& data = p.data;
  const double h = p.h;
  const Eigen::Map<const Eigen::VectorXd> q(q_data, nq_), v(v_data, nv_), tau(tau_data, nv_);
  Eigen::Map<Eigen::VectorXd> impulse(impulse_data, 3 * contacts_);
  if (push != nullptr) {  // the push as a force in the root joint's frame
    const Eigen::Matrix3d rotation =
        Eigen::Quaterniond(q[6], q[3], q[4], q[5]).toRotationMatrix();
    p.fext[1] = pin::Force(rotation.transpose() * ConstVector3(push), Eigen::Vector3d::Zero());
  }
  for (size_t i = 0; i < p.cmodels.size(); ++i) p.cmodels[i].calc(model, data, p.cdatas[i]);
  p.cholesky->compute(model, data, p.cmodels, p.cdatas, 1e-12);
  p.jacobian.setZero();
  pin::getConstraintsJacobian(model, data, p.cmodels, p.cdatas, p.jacobian);
  if (push != nullptr)
    p.v_free = v + h * pin::aba(model, data, q, v, tau, p.fext);
  else
    p.v_free = v + h * pin::aba(model, data, q, v, tau);
  p.g = p.jacobian * p.v_free;
  for (int i = 0; i < contacts_; ++i) {
    const double gap = p.gap[i];
    p.g[3 * i + 2] += (gap > 0.0 ? gap : p.baumgarte * gap) / h;
  }
  p.result.setConstraintImpulseGuess(impulse);
  auto delassus = p.cholesky->getDelassusOperatorCholeskyExpression();
  const bool converged = p.solver.solve(delassus, p.g, p.cmodels, p.cdatas, p.settings, p.result);
  p.impulse.resize(3 * contacts_);
  p.result.retrieveConstraintImpulses(p.impulse);
  impulse = p.impulse;
  p.tau_c = tau + p.jacobian.transpose() * (p.impulse / h);
  Eigen::Map<Eigen::VectorXd> v_next(v_next_data, nv_), q_next(q_next_data, nq_);
  if (push != nullptr)
    v_next = v + h * pin::aba(model, data, q, v, p.tau_c, p.fext);
  else
    v_next = v + h * pin::aba(model, data, q, v, p.tau_c);
  pin::integrate(model, q, (h * v_next).eval(), q_next);
  p.sigma = p.jacobian * v_next;
  for (int i = 0; i < contacts_; ++i) {
    tangent_data[2 * i] = p.sigma[3 * i];
    tangent_data[2 * i + 1] = p.sigma[3 * i + 1];
  }
  return SubstepReport{converged, int(p.result.iterations)};
}

}  // namespace l1wbc
