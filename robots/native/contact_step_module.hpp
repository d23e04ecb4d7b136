// What the extension's module (wbc/wholebody/native/module.cpp) takes from
// robots/native/contact_step_module.cpp: the ContactStep binding and the model arrays'
// checked conversion, shared with the DynamicsPass binding.
#pragma once

#include <vector>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include "dynamics_pass.hpp"

namespace l1wbc {

/// A ModelSpec from the arrays robots/compiled_pass.py hands over (no frames).
ModelSpec model_spec(std::vector<int> kinds, std::vector<int> parents,
                     std::vector<double> placements, std::vector<double> axes,
                     std::vector<double> inertias, std::vector<double> armature,
                     const std::vector<double>& gravity, int nq, int nv);

/// Registers _l1wbc_tick.ContactStep.
void bind_contact_step(nanobind::module_& m);

}  // namespace l1wbc
