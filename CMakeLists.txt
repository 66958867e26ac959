# The compiled core (atrias_pin._plant_core: the plant, the stance terms, the controller's kernels and
# tick), built by scikit-build-core at pip install; loaded by atrias_pin/compiled_core.py.
#
# Pinocchio, Eigen and Boost come from the wheels of the build environment (pyproject.toml's
# [build-system] requires: libpinocchio, cmeel-eigen): cmeel installs them with their CMake package
# configs under <site-packages>/cmeel.prefix, which `python -m cmeel cmake` lists. The compile
# definitions (BOOST_MPL_LIMIT_LIST_SIZE=30 and friends) come from Pinocchio's package config.
#
# Without a C++ compiler the core is not built and the package installs with its Python plant
# only (a warning here; atrias_pin warns again at run time, see atrias_pin/sim/compiled.py).
cmake_minimum_required(VERSION 3.18...3.31)
project(atrias_pin_core LANGUAGES NONE)

option(ATRIAS_BUILD_CORE "Build the compiled core (atrias_pin._plant_core)" ON)
if(NOT ATRIAS_BUILD_CORE)
  message(STATUS "atrias-pin: ATRIAS_BUILD_CORE=OFF: the compiled plant core is not built")
  return()
endif()

include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  message(WARNING
    "atrias-pin: no C++ compiler found, so the compiled plant core is NOT built: atrias_pin will "
    "run its Python plant (the same laws, 10-20 times slower). To build the core, install a C++17 "
    "compiler (Debian/Ubuntu: apt-get install g++) and reinstall (pip install -e .).")
  return()
endif()
enable_language(CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)

# The cmeel prefixes of the Python environment (Pinocchio, coal, Boost, Eigen, urdfdom...).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
  OUTPUT_VARIABLE ATRIAS_CMEEL_PREFIXES
  OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _cmeel_rc
  ERROR_QUIET)
if(NOT _cmeel_rc EQUAL 0 OR ATRIAS_CMEEL_PREFIXES STREQUAL "")
  message(FATAL_ERROR
    "atrias-pin: `${Python_EXECUTABLE} -m cmeel cmake` found no cmeel prefix: the build needs the "
    "libpinocchio and cmeel-eigen wheels in its environment (pyproject.toml [build-system] "
    "requires; with --no-build-isolation install them first: pip install libpinocchio==4.1.0 "
    "cmeel-eigen)")
endif()
string(REPLACE ":" ";" ATRIAS_CMEEL_PREFIXES "${ATRIAS_CMEEL_PREFIXES}")
list(PREPEND CMAKE_PREFIX_PATH ${ATRIAS_CMEEL_PREFIXES})
message(STATUS "atrias-pin: cmeel prefixes: ${ATRIAS_CMEEL_PREFIXES}")

set(Boost_NO_WARN_NEW_VERSIONS ON) # FindBoost, called by the configs, does not know 1.90 yet
find_package(pinocchio 4.1 REQUIRED CONFIG)
message(STATUS "atrias-pin: Pinocchio ${pinocchio_VERSION} from ${pinocchio_DIR}")

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT
  OUTPUT_STRIP_TRAILING_WHITESPACE)
find_package(nanobind CONFIG REQUIRED)

# The physics (Pinocchio's algorithms come precompiled from libpinocchio_default.so).
add_library(atrias_plant_physics STATIC
  src/plant_core/plant_core.cpp
  src/plant_core/laws.cpp
  src/plant_core/stance_core.cpp
  src/plant_core/control_core.cpp
  src/plant_core/estimator_core.cpp
  src/plant_core/running_core.cpp
  src/plant_core/model_io.cpp)
target_include_directories(atrias_plant_physics PUBLIC src/plant_core)
target_link_libraries(atrias_plant_physics PUBLIC pinocchio::pinocchio_default Boost::serialization)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # Pinocchio's headers warn a lot under -Wall; keep our own code clean
  target_compile_options(atrias_plant_physics PRIVATE -Wall -Wno-unused-local-typedefs)
endif()

# The bindings (no Pinocchio header: they only see plant_core.hpp and Eigen).
option(ATRIAS_CORE_NOSTRIP "Keep the symbols of the core (for profiling)" OFF)
if(ATRIAS_CORE_NOSTRIP)
  set(_nb_strip NOSTRIP)
endif()
nanobind_add_module(_plant_core NB_STATIC ${_nb_strip} src/plant_core/bindings.cpp)
# (the worker pool of step_plants, src/plant_core/thread_pool.hpp)
find_package(Threads REQUIRED)
target_link_libraries(_plant_core PRIVATE atrias_plant_physics Threads::Threads)
target_compile_definitions(_plant_core PRIVATE ATRIAS_PINOCCHIO_VERSION="${pinocchio_VERSION}")

# At run time libpinocchio_default.so and Boost's libraries are those of the same wheels, installed
# beside atrias_pin: <site-packages>/atrias_pin/ -> <site-packages>/cmeel.prefix/lib.
# (atrias_pin/compiled_core.py also imports pinocchio first, which loads them.)
set_target_properties(_plant_core PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib")

install(TARGETS _plant_core LIBRARY DESTINATION atrias_pin)
