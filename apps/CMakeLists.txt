#Command - line tools.They need CLI11, fmt and libpng(and OpenMesh for mesh files).
if (NOT(CLI11_FOUND AND fmt_FOUND AND PNG_FOUND AND TARGET trailbvh_io))
  message(STATUS "trailbvh: apps off (need CLI11, fmt, libpng and OpenMesh)")
  return()
endif()

add_library(trailbvh_appkit STATIC appkit.cpp)
target_link_libraries(trailbvh_appkit PUBLIC trailbvh trailbvh_io fmt::fmt PNG::PNG
                      PRIVATE trailbvh_warnings)
target_include_directories(trailbvh_appkit PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
if(TRAILBVH_FUZZ)
  return()  # the fuzz build needs the readers (and the CLI's CSV reader), not the programs
endif()

add_executable(trailbvh_cli trailbvh.cpp)
set_target_properties(trailbvh_cli PROPERTIES OUTPUT_NAME trailbvh)
target_link_libraries(trailbvh_cli PRIVATE trailbvh_appkit CLI11::CLI11 trailbvh_warnings)
install(TARGETS trailbvh_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

#Photon density estimation : a library(tested) and the demo app.
add_library(trailbvh_photon STATIC photon/photon.cpp)
target_link_libraries(trailbvh_photon PUBLIC trailbvh PRIVATE trailbvh_warnings)
target_include_directories(trailbvh_photon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
add_executable(photon_demo photon_demo.cpp)
target_link_libraries(photon_demo PRIVATE trailbvh_photon trailbvh_appkit CLI11::CLI11 trailbvh_warnings)
install(TARGETS photon_demo RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

if(NOT TRAILBVH_BUILD_BENCH)
  return()  # the sanitizer build: the benchmark has no tests, and its peers take minutes to compile there
endif()

#trailbench : overvisit tables and speed against the peers found on this machine.
add_executable(trailbench bench/trailbench.cpp bench/bench.cpp bench/speed.cpp bench/batch.cpp bench/heap.cpp)
target_link_libraries(trailbench PRIVATE trailbvh trailbvh_io fmt::fmt CLI11::CLI11 trailbvh_warnings)
find_package(embree 3 CONFIG QUIET)
if(embree_FOUND)
  target_sources(trailbench PRIVATE bench/peer_embree.cpp)
  target_link_libraries(trailbench PRIVATE embree)
  target_compile_definitions(trailbench PRIVATE TRAILBVH_BENCH_EMBREE)
endif()
find_path(TRAILBVH_NANOFLANN_INCLUDE nanoflann.hpp)
if(TRAILBVH_NANOFLANN_INCLUDE)
  target_sources(trailbench PRIVATE bench/peer_nanoflann.cpp)
  target_compile_definitions(trailbench PRIVATE TRAILBVH_BENCH_NANOFLANN)
endif()
# PicoTree: a pinned copy of its headers beside the project (../shared/peers), never in it.
set(TRAILBVH_PICOTREE_DIR "${PROJECT_SOURCE_DIR}/../shared/peers/pico_tree"
    CACHE PATH "folder holding PicoTree's pico_tree/ headers (benchmark peer)")
if(EXISTS "${TRAILBVH_PICOTREE_DIR}/pico_tree/kd_tree.hpp")
  target_sources(trailbench PRIVATE bench/peer_picotree.cpp)
  set_source_files_properties(bench/peer_picotree.cpp PROPERTIES INCLUDE_DIRECTORIES "${TRAILBVH_PICOTREE_DIR}")
  target_compile_definitions(trailbench PRIVATE TRAILBVH_BENCH_PICOTREE)
endif()
# tinybvh: the pinned single header beside the project. Its BVH8_CPU / BVH4_CPU need AVX2 and
# FMA, given to that one file only (trailbench checks the CPU before it runs them); the header is
# included as a system header, so its warnings stay out of our -Werror build.
set(TRAILBVH_TINYBVH_DIR "${PROJECT_SOURCE_DIR}/../shared/peers/tinybvh"
    CACHE PATH "folder holding tinybvh's tiny_bvh.h (benchmark peer)")
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag("-mavx2 -mfma" TRAILBVH_CXX_HAS_AVX2)
if(EXISTS "${TRAILBVH_TINYBVH_DIR}/tiny_bvh.h" AND TRAILBVH_CXX_HAS_AVX2
   AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  target_sources(trailbench PRIVATE bench/peer_tinybvh.cpp)
  set_source_files_properties(bench/peer_tinybvh.cpp PROPERTIES COMPILE_OPTIONS
                              "-isystem;${TRAILBVH_TINYBVH_DIR};-mavx2;-mfma")
  target_compile_definitions(trailbench PRIVATE TRAILBVH_BENCH_TINYBVH)
endif()
# Mantis (closest point): its two sources compiled into trailbench (its own CMakeLists wants CMake
# 3.26): mantis.cpp with -march=native, geogram's Delaunay_psm.cpp without FMA contraction (its
# exact predicates need it) and without fast-math; third-party code, so no warnings.
set(TRAILBVH_MANTIS_DIR "${PROJECT_SOURCE_DIR}/../shared/peers/mantis"
    CACHE PATH "folder holding Mantis's mantis.h, mantis.cpp and Delaunay_psm.* (benchmark peer)")
if(EXISTS "${TRAILBVH_MANTIS_DIR}/mantis.cpp" AND EXISTS "${TRAILBVH_MANTIS_DIR}/Delaunay_psm.cpp")
  target_sources(trailbench PRIVATE bench/peer_mantis.cpp "${TRAILBVH_MANTIS_DIR}/mantis.cpp"
                                    "${TRAILBVH_MANTIS_DIR}/Delaunay_psm.cpp")
  set_source_files_properties(bench/peer_mantis.cpp PROPERTIES COMPILE_OPTIONS "-isystem;${TRAILBVH_MANTIS_DIR}")
  set_source_files_properties("${TRAILBVH_MANTIS_DIR}/mantis.cpp" PROPERTIES COMPILE_OPTIONS "-w;-march=native")
  set_source_files_properties("${TRAILBVH_MANTIS_DIR}/Delaunay_psm.cpp" PROPERTIES COMPILE_OPTIONS
                              "-w;-ffp-contract=off;-fno-fast-math")
  target_compile_definitions(trailbench PRIVATE TRAILBVH_BENCH_MANTIS)
endif()
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(TRAILBVH_FLANN QUIET IMPORTED_TARGET flann)
endif()
if(TRAILBVH_FLANN_FOUND)
  target_sources(trailbench PRIVATE bench/peer_flann.cpp)
  target_link_libraries(trailbench PRIVATE PkgConfig::TRAILBVH_FLANN)
  target_compile_definitions(trailbench PRIVATE TRAILBVH_BENCH_FLANN)
endif()
find_package(CGAL CONFIG QUIET)
if(CGAL_FOUND)
#Its own library : CGAL::CGAL adds - frounding - math, which must stay out of the hot code.
  add_library(trailbench_cgal STATIC bench/peer_cgal.cpp)
  target_link_libraries(trailbench_cgal PRIVATE trailbvh CGAL::CGAL)
  target_include_directories(trailbench_cgal PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/bench)
  target_link_libraries(trailbench PRIVATE trailbench_cgal)
  target_compile_definitions(trailbench PRIVATE TRAILBVH_BENCH_CGAL)
endif()
find_library(TRAILBVH_PCL_KDTREE_LIBRARY pcl_kdtree)
if(TRAILBVH_WITH_PCL AND TRAILBVH_PCL_KDTREE_LIBRARY AND TRAILBVH_FLANN_FOUND)
  target_sources(trailbench PRIVATE bench/peer_pcl.cpp)
  target_include_directories(trailbench SYSTEM PRIVATE ${TRAILBVH_PCL_INCLUDE_DIR})
  target_link_libraries(trailbench PRIVATE ${TRAILBVH_PCL_KDTREE_LIBRARY} ${TRAILBVH_PCL_COMMON_LIBRARY})
  target_compile_definitions(trailbench PRIVATE TRAILBVH_BENCH_PCL)
endif()
