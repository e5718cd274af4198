cmake_minimum_required(VERSION 3.25)
project(trailbvh VERSION 1.5.0 LANGUAGES CXX
        DESCRIPTION "BVH spatial queries with stackless restart-trail traversal")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

option(TRAILBVH_BUILD_TESTS "Build the GoogleTest suite" ON)
option(TRAILBVH_BUILD_APPS "Build the command-line tools" ON)
option(TRAILBVH_BUILD_BENCH "Build trailbench, the benchmark against the peers (with TRAILBVH_BUILD_APPS)" ON)
option(TRAILBVH_WERROR "Treat warnings in trailbvh's own code as errors" ON)
option(TRAILBVH_NATIVE "Compile for the build machine's CPU (-march=native)" OFF)
set(TRAILBVH_SANITIZE "" CACHE STRING "Sanitizers for the build, e.g. address,undefined")
option(TRAILBVH_PYTHON "The Python extension module (python/, built by pip install . through scikit-build-core)" OFF)
option(TRAILBVH_FUZZ "libFuzzer targets for the file readers (clang; builds the readers and nothing else)" OFF)
# The SIMD code (geometry/simd.hpp decides it): AUTO uses what the compiler targets (SSE on every
# x86-64, AVX too with TRAILBVH_NATIVE on a CPU that has it); AVX2 adds -mavx2; PORTABLE forces
# the plain loops.
set(TRAILBVH_SIMD AUTO CACHE STRING "Wide-node test: AUTO, AVX2, SSE or PORTABLE")
set_property(CACHE TRAILBVH_SIMD PROPERTY STRINGS AUTO AVX2 SSE PORTABLE)

# ---- dependencies -----------------------------------------------------------------------------
# The core needs only Eigen. Everything else is an optional target, on when found.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
find_package(OpenMesh CONFIG QUIET)   # CONFIG: CGAL ships a FindOpenMesh.cmake that fails here
find_package(PNG QUIET)
find_package(CLI11 CONFIG QUIET)
find_package(fmt CONFIG QUIET)
option(TRAILBVH_WITH_OPENMESH "Mesh and point input (OBJ, PLY, OFF, STL) through OpenMesh" ${OpenMesh_FOUND})
# PCL: only pcl_io and pcl_common are needed. PCL's own CMake config drags in VTK (whose config
# fails here without MPI's C target) and takes seconds, so find the two libraries directly.
find_path(TRAILBVH_PCL_INCLUDE_DIR pcl/io/pcd_io.h PATH_SUFFIXES pcl-1.14 pcl-1.13 pcl-1.12 pcl-1.11 pcl-1.10)
find_library(TRAILBVH_PCL_IO_LIBRARY pcl_io)
find_library(TRAILBVH_PCL_COMMON_LIBRARY pcl_common)
find_package(Boost QUIET)
set(_pcl_found OFF)
if(TRAILBVH_PCL_INCLUDE_DIR AND TRAILBVH_PCL_IO_LIBRARY AND TRAILBVH_PCL_COMMON_LIBRARY AND Boost_FOUND)
  set(_pcl_found ON)
endif()
option(TRAILBVH_WITH_PCL "PCL as a peer in trailbench (PCD files are read without it)" ${_pcl_found})

# ---- warnings and sanitizers for our own targets -------------------------------------------------
add_library(trailbvh_warnings INTERFACE)
target_compile_options(trailbvh_warnings INTERFACE -Wall -Wextra -Wpedantic
                       $<$<BOOL:${TRAILBVH_WERROR}>:-Werror>)
if(TRAILBVH_NATIVE)
  add_compile_options(-march=native)
endif()
if(TRAILBVH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "TRAILBVH_FUZZ needs clang (e.g. -DCMAKE_CXX_COMPILER=clang++-14)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(TRAILBVH_SANITIZE)
  add_compile_options(-fsanitize=${TRAILBVH_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${TRAILBVH_SANITIZE})
endif()

# ---- the core library ---------------------------------------------------------------------------
set(_trailbvh_sources src/build.cpp src/collapse.cpp src/quantize.cpp src/procedural.cpp src/triangle_mesh.cpp)
if(NOT TRAILBVH_FUZZ)
  # The compiled queries. The fuzz build tests the file readers, which call none of them, and
  # these (every traversal x visitor x tree) are its slowest units by far. The single queries and
  # each query's batch are files of their own, so that they compile side by side.
  list(APPEND _trailbvh_sources src/mesh.cpp src/mesh_intersect_batch.cpp src/mesh_occluded_batch.cpp
       src/mesh_closest_point_batch.cpp src/interleave.cpp src/points.cpp src/points_knn_batch.cpp
       src/points_radius_batch.cpp)
endif()
add_library(trailbvh ${_trailbvh_sources})
add_library(trailbvh::trailbvh ALIAS trailbvh)
target_include_directories(trailbvh PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(trailbvh PUBLIC Eigen3::Eigen Threads::Threads PRIVATE $<BUILD_INTERFACE:trailbvh_warnings>)
target_compile_features(trailbvh PUBLIC cxx_std_20)
# No fused multiply-adds behind our back: a restart must compute every key exactly as the first
# descent did, and a primitive's distance with the same rounding as its box's (docs/TRAILS.md, points 2 and 3).
# PUBLIC, because the traversal code is in headers compiled by the user.
target_compile_options(trailbvh PUBLIC $<$<CXX_COMPILER_ID:GNU,Clang>:-ffp-contract=off>)
if(TRAILBVH_SIMD STREQUAL "AVX2")
  target_compile_options(trailbvh PUBLIC -mavx2)
elseif(TRAILBVH_SIMD STREQUAL "PORTABLE")
  target_compile_definitions(trailbvh PUBLIC TRAILBVH_PORTABLE)
elseif(NOT TRAILBVH_SIMD MATCHES "^(AUTO|SSE)$")
  message(FATAL_ERROR "TRAILBVH_SIMD must be AUTO, AVX2, SSE or PORTABLE (got ${TRAILBVH_SIMD})")
endif()
set_target_properties(trailbvh PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME trailbvh)
set(_trailbvh_targets trailbvh)
# The flags the public headers need, for the pkg-config file (the CMake package carries them on
# the target).
set(_pc_cflags "-ffp-contract=off")
if(TRAILBVH_SIMD STREQUAL "AVX2")
  string(APPEND _pc_cflags " -mavx2")
elseif(TRAILBVH_SIMD STREQUAL "PORTABLE")
  string(APPEND _pc_cflags " -DTRAILBVH_PORTABLE")
endif()

# ---- optional: mesh and point input (OpenMesh for STL; OBJ, PLY, OFF, XYZ and PCD are read by
# trailbvh's own readers). A shared library, so that OpenMesh stays private; static (and
# position-independent) inside the Python module, which must not depend on a library outside it.
if(TRAILBVH_PYTHON)
  set(_io_kind STATIC)
else()
  set(_io_kind SHARED)
endif()
if(TRAILBVH_WITH_OPENMESH)
  add_library(trailbvh_io ${_io_kind} src/io/mesh_io.cpp src/io/obj_off.cpp src/io/ply.cpp src/io/pcd.cpp
              src/io/point_io.cpp)
  add_library(trailbvh::io ALIAS trailbvh_io)
  target_link_libraries(trailbvh_io PUBLIC trailbvh PRIVATE OpenMeshCore $<BUILD_INTERFACE:trailbvh_warnings>)
  set_target_properties(trailbvh_io PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME io VERSION ${PROJECT_VERSION}
                        SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
  list(APPEND _trailbvh_targets trailbvh_io)
endif()

# ---- apps and tests -----------------------------------------------------------------------------
if(TRAILBVH_BUILD_APPS)
  add_subdirectory(apps)
endif()
if(TRAILBVH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(TRAILBVH_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(TRAILBVH_PYTHON)
  if(NOT TRAILBVH_WITH_OPENMESH)
    message(FATAL_ERROR "the Python module needs the file readers (TRAILBVH_WITH_OPENMESH, libopenmesh-dev)")
  endif()
  add_subdirectory(python)
endif()

# ---- install and package --------------------------------------------------------------------
install(TARGETS ${_trailbvh_targets} EXPORT trailbvhTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT trailbvhTargets NAMESPACE trailbvh:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/trailbvh)
set(TRAILBVH_PACKAGE_HAS_IO ${TRAILBVH_WITH_OPENMESH})
configure_package_config_file(cmake/trailbvhConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/trailbvhConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/trailbvh)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/trailbvhConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
# pkg-config, as nanoflann ships one: `pkg-config --cflags --libs trailbvh`.
# Relocatable: the prefix is found from where the .pc file lies.
file(RELATIVE_PATH _pc_up "/p/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/p")
configure_file(cmake/trailbvh.pc.in ${CMAKE_CURRENT_BINARY_DIR}/trailbvh.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/trailbvh.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/trailbvhConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/trailbvhConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/trailbvh)
