// One internal step of the Pinocchio contact plant (robots/contact_plant.py) compiled:
// point contacts on the flat ground z = 0 or, in two calls around the caller's ground
// query, on a shaped one; Pinocchio's ADMM solver of the conic contact problem,
// semi-implicit Euler. The same algorithm, call for call, as
// ContactPlant._substep's Python path, which stays the reference (tested substep by
// substep and over whole runs).
#pragma once

#include <memory>
#include <vector>

#include "dynamics_pass.hpp"

namespace l1wbc {

/// The plant's contacts and solver settings, as robots/contact_plant.py holds them.
struct ContactSpec {
  std::vector<int> joints;      // each contact's parent joint
  std::vector<double> offsets;  // 3 per contact: the sphere centre in the joint's frame [m]
  double mu = 0.7;              // Coulomb friction coefficient
  double foot_radius = 0.0;     // contact sphere radius [m]
  double timestep = 5e-4;       // internal step h [s]
  double baumgarte = 0.2;       // fraction of a penetration corrected per step
  double tolerance = 1e-9;      // ADMM feasibility and complementarity tolerances
};

/// What one step reports beside its arrays.
struct SubstepReport {
  bool converged;  // the ADMM solver met its tolerances
  int iterations;  // ADMM iterations
};

class ContactStep {
 public:
  ContactStep(const ModelSpec& model, const ContactSpec& contacts);
  ~ContactStep();
  ContactStep(const ContactStep&) = delete;
  ContactStep& operator=(const ContactStep&) = delete;

  int nq() const { return nq_; }
  int nv() const { return nv_; }
  int contacts() const { return contacts_; }

  /// One step h from (q, v) under the joint efforts tau (nv) [N m] and, when push is not
  /// null, a world-frame force push (3) [N] at the root joint's origin. impulse (3 per
  /// contact) [N s] holds the solver's warm start in and the contact impulses out (world
  /// axes); points (3 per contact) [m] receives the contact points at the step's start,
  /// tangent (2 per contact) [m/s] the contact points' tangential velocities after it.
  SubstepReport substep(const double* q, const double* v, const double* tau,
                        const double* push, double* q_next, double* v_next, double* impulse,
                        double* points, double* tangent);

  /// On a shaped ground, a step's first half: the configuration's CRBA, and the foot
  /// spheres' centres (3 per contact) [m, world] written to ``centres``, for the caller's
  /// ground to find each one's nearest point.
  void centres(const double* q, double* centres);

  /// The step's second half, after centres(q) at the same q: the ground's contact frames
  /// (9 per contact: a rotation, row-major, with columns t1, t2, n), the nearest ground
  /// points (3 per contact) [m] and the centres' signed distances (1 per contact) [m]
  /// place the constraints; then as substep(), the impulses in each ground frame's axes.
  SubstepReport substep_on_ground(const double* q, const double* v, const double* tau,
                                  const double* push, const double* frames,
                                  const double* nearest, const double* distance,
                                  double* q_next, double* v_next, double* impulse,
                                  double* points, double* tangent);

 private:
  struct Impl;
  SubstepReport solve(const double* q, const double* v, const double* tau, const double* push,
                      double* q_next, double* v_next, double* impulse, double* tangent);
  std::unique_ptr<Impl> impl_;
  int nq_, nv_, contacts_;
};

}  // namespace l1wbc
