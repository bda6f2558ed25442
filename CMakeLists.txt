# The compiled kernel haptic_pin._kernel (C++17, nanobind) against Pinocchio from the
# libpinocchio wheel (headers, CMake config and shared libraries under site-packages/cmeel.prefix).
cmake_minimum_required(VERSION 3.26...3.31)
project(haptic_pin_kernel LANGUAGES NONE)

include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  message(FATAL_ERROR
    "haptic-pin: no C++ compiler found. Building the compiled kernel (haptic_pin._kernel) needs a "
    "C++17 compiler: install one (e.g. 'apt-get install g++') or point CXX at it, then run pip again.")
endif()
enable_language(CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module NumPy)

# cmeel installs its packages under site-packages/cmeel.prefix, which CMake does not search.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
  OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE CMEEL_RESULT)
if(NOT CMEEL_RESULT EQUAL 0 OR CMEEL_PREFIX STREQUAL "")
  message(FATAL_ERROR "haptic-pin: 'python -m cmeel cmake' failed: the build needs the cmeel, libpinocchio, "
                      "cmeel-eigen and cmeel-urdfdom-headers wheels (build requirements in pyproject.toml)")
endif()
string(REPLACE ":" ";" CMEEL_PREFIX "${CMEEL_PREFIX}")
list(PREPEND CMAKE_PREFIX_PATH ${CMEEL_PREFIX})

find_package(pinocchio CONFIG REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE)
find_package(nanobind CONFIG REQUIRED)

# NOMINSIZE: nanobind would build with -Os. No host flags (-march=native): the shipped Pinocchio
# libraries are built for plain x86-64, and a different Eigen alignment crashes.
nanobind_add_module(_kernel NOMINSIZE src/kernel.cpp src/loop.cpp src/law_elements.cpp src/rt.cpp)
# the device interface of the real-time loop (src/rt.cpp), shipped beside the module for plugins
target_include_directories(_kernel PRIVATE haptic_pin/include)
find_package(Threads REQUIRED)
# -O3: Pinocchio's small spatial products (SE3 actions, inertia times motion) inline, ~6 % of a
# task_dynamics call. (No -ffast-math: the kernel's passes equal Pinocchio's own calls to the bit.)
target_compile_options(_kernel PRIVATE -O3)
target_link_libraries(_kernel PRIVATE pinocchio::pinocchio_default pinocchio::pinocchio_parsers Python::NumPy
                      Threads::Threads ${CMAKE_DL_LIBS} rt)
set_target_properties(_kernel PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib" BUILD_WITH_INSTALL_RPATH OFF)
install(TARGETS _kernel LIBRARY DESTINATION haptic_pin)
