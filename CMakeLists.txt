# The compiled kernels of rangeloc: one extension module, rangeloc.hazmat._core,
# built by scikit-build-core (pip install .) with nanobind.
cmake_minimum_required(VERSION 3.18...3.31)
project(rangeloc_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# Sanitizer builds (see tools/sanitize.sh): -DRANGELOC_SANITIZE=address,undefined
set(RANGELOC_SANITIZE "" CACHE STRING "comma-separated -fsanitize= list for a debug build of the kernels")

set(HAZMAT ${CMAKE_CURRENT_SOURCE_DIR}/src/rangeloc/hazmat)
nanobind_add_module(_core NB_STATIC
  ${HAZMAT}/_core.cpp
  ${HAZMAT}/grid.cpp
  ${HAZMAT}/pairs.cpp
  ${HAZMAT}/curves.cpp
  ${HAZMAT}/roots.cpp
  ${HAZMAT}/blocking.cpp
  ${HAZMAT}/areas.cpp
  ${HAZMAT}/raycast.cpp
  ${HAZMAT}/records.cpp
  ${HAZMAT}/cells.cpp
  ${HAZMAT}/witnesses.cpp
)
target_include_directories(_core PRIVATE ${HAZMAT})
# The area kernels run their splitting stage on a few threads of their own.
find_package(Threads REQUIRED)
target_link_libraries(_core PRIVATE Threads::Threads)
# No contraction of a * b + c into fused multiply-adds: the kernels' rounding
# then matches the numpy references operation for operation.
# -fno-math-errno: sqrt inlines without a check for errno (no result changes).
# -O3 (after nanobind's -Os for modules): the kernels are the hot loops.
target_compile_options(_core PRIVATE -Wall -Wextra -ffp-contract=off -fno-math-errno $<$<CONFIG:Release,RelWithDebInfo>:-O3>)
if(RANGELOC_SANITIZE)
  target_compile_options(_core PRIVATE -fsanitize=${RANGELOC_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all -g)
  target_link_options(_core PRIVATE -fsanitize=${RANGELOC_SANITIZE})
endif()

install(TARGETS _core LIBRARY DESTINATION rangeloc/hazmat)
