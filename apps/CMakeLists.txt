# Command-line tools. They need CLI11, fmt and libpng (and OpenMesh for mesh files).
if(NOT (CLI11_FOUND AND fmt_FOUND AND PNG_FOUND AND TARGET trailbvh_io))
  message(STATUS "trailbvh: apps off (need CLI11, fmt, libpng and OpenMesh)")
  return()
endif()

add_library(trailbvh_appkit STATIC appkit.cpp)
target_link_libraries(trailbvh_appkit PUBLIC trailbvh trailbvh_io fmt::fmt PNG::PNG
                      PRIVATE trailbvh_warnings)
target_include_directories(trailbvh_appkit PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

add_executable(trailbvh_cli trailbvh.cpp)
set_target_properties(trailbvh_cli PROPERTIES OUTPUT_NAME trailbvh)
target_link_libraries(trailbvh_cli PRIVATE trailbvh_appkit CLI11::CLI11 trailbvh_warnings)
install(TARGETS trailbvh_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# Photon density estimation: a library (tested) and the demo app.
add_library(trailbvh_photon STATIC photon/photon.cpp)
target_link_libraries(trailbvh_photon PUBLIC trailbvh PRIVATE trailbvh_warnings)
target_include_directories(trailbvh_photon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
add_executable(photon_demo photon_demo.cpp)
target_link_libraries(photon_demo PRIVATE trailbvh_photon trailbvh_appkit CLI11::CLI11 trailbvh_warnings)
install(TARGETS photon_demo RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# trailbench: overvisit tables and speed against the peers found on this machine.
add_executable(trailbench bench/trailbench.cpp bench/bench.cpp bench/speed.cpp)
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
