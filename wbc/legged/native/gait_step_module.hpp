// What the extension's module (wbc/wholebody/native/module.cpp) takes from
// wbc/legged/native/gait_step_module.cpp: the GaitStep binding.
#pragma once

#include <nanobind/nanobind.h>

namespace l1wbc {

/// Registers _l1wbc_tick.GaitStep (wrapped by wbc/legged/stepping.py's Stepper).
void bind_gait_step(nanobind::module_& m);

}  // namespace l1wbc
