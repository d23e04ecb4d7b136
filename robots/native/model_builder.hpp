// A pinocchio::Model rebuilt from a ModelSpec (the Python model's own numbers). Included
// only by the translation units that use Pinocchio (robots/native/*.cpp).
#pragma once

#include <pinocchio/multibody.hpp>

#include "dynamics_pass.hpp"

namespace l1wbc {

/// The model's joints, link inertias, armature and gravity as ``spec`` gives them (its frames
/// are not added); checks that nq and nv are the Python model's.
pinocchio::Model build_model(const ModelSpec& spec);

/// A placement from 12 numbers (rotation row-major, then translation) at values[12 i].
pinocchio::SE3 placement_at(const std::vector<double>& values, size_t i);

}  // namespace l1wbc
