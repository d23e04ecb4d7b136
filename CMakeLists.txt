# The compiled whole-body tick (_l1wbc_tick), built by scikit-build-core at install.
#
# A top-level module, not one inside `wbc`: a source tree on sys.path (the tests run from
# a clone) then never shadows the installed extension.
#
# Optional by design: without a C++ compiler (or its headers) the package installs
# without it and runs the Python path, which says so once (`l1wbc --version`).
# (l1/native/: the L1 step, Eigen only.)
# Headers come from the build requirements' wheels: Eigen from cmeel-eigen, ProxSuite's
# header-only C++ from the proxsuite wheel, Pinocchio's (header-only use: nothing of the pin
# wheel is linked) and Boost's from libpinocchio and cmeel-boost (all under cmeel's
# prefix), nanobind's own. Without Pinocchio's headers the seam is built alone and the
# compiled Pinocchio pass (robots/native/) is left out.
cmake_minimum_required(VERSION 3.18)
project(l1wbc LANGUAGES NONE)

include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  message(WARNING "l1wbc: no C++ compiler found; installing the Python path only")
  return()
endif()
enable_language(CXX)

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
  OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
find_path(EIGEN_INCLUDE Eigen/Dense HINTS "${CMEEL_PREFIX}/include/eigen3")
find_path(PROXSUITE_INCLUDE proxsuite/proxqp/dense/dense.hpp HINTS "${CMEEL_PREFIX}/include")
find_path(PINOCCHIO_INCLUDE pinocchio/multibody.hpp HINTS "${CMEEL_PREFIX}/include")
find_path(BOOST_INCLUDE boost/variant.hpp HINTS "${CMEEL_PREFIX}/include")
find_package(nanobind CONFIG QUIET)
if(NOT EIGEN_INCLUDE OR NOT PROXSUITE_INCLUDE OR NOT nanobind_FOUND)
  message(WARNING "l1wbc: Eigen (${EIGEN_INCLUDE}), ProxSuite (${PROXSUITE_INCLUDE}) or "
                  "nanobind (${nanobind_ROOT}) not found; installing the Python path only")
  return()
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

nanobind_add_module(_l1wbc_tick NB_STATIC NOMINSIZE
  wbc/wholebody/native/module.cpp
  wbc/wholebody/native/tick.cpp
  wbc/qp/native/realized_force.cpp
  wbc/legged/native/gait_step.cpp
  wbc/legged/native/gait_step_module.cpp
  l1/native/l1_kernel.cpp)
target_include_directories(_l1wbc_tick SYSTEM PRIVATE "${EIGEN_INCLUDE}" "${PROXSUITE_INCLUDE}")
# Eigen's and ProxQP's arithmetic in the order the Python reference is compared against:
# no -ffast-math, no FMA contraction (bit-for-bit repeatable runs on every machine).
target_compile_options(_l1wbc_tick PRIVATE -ffp-contract=off)
target_compile_definitions(_l1wbc_tick PRIVATE EIGEN_MPL2_ONLY)
if(PINOCCHIO_INCLUDE AND BOOST_INCLUDE)
  # Two translation units hold Pinocchio's algorithms (the controller's pass and the
  # contact plant's step); Boost.MPL's limits as Pinocchio's own CMake config sets them.
  # (the trunk PD, wbc/legged/native/, uses only Pinocchio's spatial algebra)
  target_sources(_l1wbc_tick PRIVATE robots/native/dynamics_pass.cpp
                 robots/native/contact_step.cpp robots/native/contact_step_module.cpp
                 wbc/wholebody/native/allocate_step.cpp
                 wbc/legged/native/trunk_pd.cpp)
  target_include_directories(_l1wbc_tick SYSTEM PRIVATE "${PINOCCHIO_INCLUDE}" "${BOOST_INCLUDE}")
  set_source_files_properties(robots/native/dynamics_pass.cpp robots/native/contact_step.cpp
    wbc/legged/native/trunk_pd.cpp
    PROPERTIES COMPILE_DEFINITIONS
    "BOOST_MPL_LIMIT_LIST_SIZE=30;BOOST_MPL_LIMIT_VECTOR_SIZE=30;BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS;BOOST_FUSION_INVOKE_MAX_ARITY=12")
  target_compile_definitions(_l1wbc_tick PRIVATE L1WBC_WITH_PINOCCHIO)
else()
  message(WARNING "l1wbc: Pinocchio's or Boost's headers not found (${PINOCCHIO_INCLUDE}, "
                  "${BOOST_INCLUDE}); building the seam without the compiled Pinocchio pass")
endif()
install(TARGETS _l1wbc_tick LIBRARY DESTINATION .)
