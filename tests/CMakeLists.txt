find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(trailbvh_tests
  test_trail.cpp
  test_build.cpp
  test_spatial.cpp
  test_raycast.cpp
  test_points.cpp
  test_wide.cpp
  test_quantized.cpp
  test_concurrency.cpp
  test_interleave.cpp)
target_link_libraries(trailbvh_tests PRIVATE trailbvh GTest::gtest_main trailbvh_warnings)
gtest_discover_tests(trailbvh_tests DISCOVERY_TIMEOUT 60)

# Allocations per query: counts every operator new, so in an executable of its own.
add_executable(trailbvh_alloc_tests test_alloc.cpp)
target_link_libraries(trailbvh_alloc_tests PRIVATE trailbvh GTest::gtest_main trailbvh_warnings)
target_include_directories(trailbvh_alloc_tests PRIVATE ${PROJECT_SOURCE_DIR}/apps)  # heap_count.hpp
# The replaced operator new and delete pair malloc with free on purpose; GCC's check of new/delete
# pairs sees only the names once they are inlined.
target_compile_options(trailbvh_alloc_tests PRIVATE $<$<CXX_COMPILER_ID:GNU>:-Wno-mismatched-new-delete>)
gtest_discover_tests(trailbvh_alloc_tests DISCOVERY_TIMEOUT 60)

# The code follows .clang-format (clang-format is one of the Quick start's packages).
find_program(TRAILBVH_CLANG_FORMAT NAMES clang-format clang-format-14)
if(TRAILBVH_CLANG_FORMAT)
  file(GLOB_RECURSE _formatted CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/include/*.hpp ${PROJECT_SOURCE_DIR}/src/*.cpp
       ${PROJECT_SOURCE_DIR}/src/*.hpp ${PROJECT_SOURCE_DIR}/apps/*.cpp ${PROJECT_SOURCE_DIR}/apps/*.hpp
       ${PROJECT_SOURCE_DIR}/tests/*.cpp ${PROJECT_SOURCE_DIR}/tests/*.hpp ${PROJECT_SOURCE_DIR}/python/src/*.cpp)
  add_test(NAME code_follows_clang_format
    COMMAND ${TRAILBVH_CLANG_FORMAT} --dry-run --Werror --style=file ${_formatted}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
else()
  message(WARNING "trailbvh: clang-format not found, the formatting test is not built")
endif()

# The API reference: Doxygen over the public headers, where every public symbol is documented and
# a warning fails (docs/Doxyfile; doxygen is one of the Quick start's packages).
find_program(TRAILBVH_DOXYGEN doxygen)
if(TRAILBVH_DOXYGEN)
  add_test(NAME api_reference_has_no_warnings
    COMMAND ${CMAKE_COMMAND} -E env TRAILBVH_API_OUT=${PROJECT_BINARY_DIR}/api ${TRAILBVH_DOXYGEN} docs/Doxyfile
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
else()
  message(WARNING "trailbvh: doxygen not found, the API reference test is not built")
endif()

# The layers follow the folders: no header includes one of a layer above it.
add_test(NAME header_layers_follow_the_folders
  COMMAND ${CMAKE_COMMAND} -DINCLUDE_DIR=${PROJECT_SOURCE_DIR}/include/trailbvh
    -P ${CMAKE_CURRENT_SOURCE_DIR}/layering.cmake)

if(TARGET trailbvh_io)
  add_executable(trailbvh_io_tests test_io.cpp)
  target_link_libraries(trailbvh_io_tests PRIVATE trailbvh_io GTest::gtest_main trailbvh_warnings)
  target_compile_definitions(trailbvh_io_tests PRIVATE
    TRAILBVH_FUZZ_REGRESSIONS="${CMAKE_CURRENT_SOURCE_DIR}/data/fuzz_regressions")
  gtest_discover_tests(trailbvh_io_tests DISCOVERY_TIMEOUT 60)
endif()

if(TARGET trailbvh_cli)
  add_executable(trailbvh_cli_tests test_cli.cpp)
  target_link_libraries(trailbvh_cli_tests PRIVATE trailbvh_io GTest::gtest_main trailbvh_warnings)
  target_compile_definitions(trailbvh_cli_tests PRIVATE
    TRAILBVH_CLI="$<TARGET_FILE:trailbvh_cli>")
  gtest_discover_tests(trailbvh_cli_tests DISCOVERY_TIMEOUT 60)
endif()

# The README's C++ example, built as written against the installed package. (Not in sanitizer
# builds: the installed package does not carry the sanitizer link flags.)
if(NOT TRAILBVH_SANITIZE)
add_test(NAME readme_example_against_installed_package
  COMMAND ${CMAKE_COMMAND}
    -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DBINARY_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_test -DCXX=${CMAKE_CXX_COMPILER}
    -DEXPECTED_VERSION=${PROJECT_VERSION} -DLIBDIR=${CMAKE_INSTALL_LIBDIR}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)
endif()

# Oracles: FLANN and CGAL, in a target of their own (CGAL adds -frounding-math to what links it).
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(FLANN QUIET IMPORTED_TARGET flann)
endif()
find_package(CGAL CONFIG QUIET)
if(FLANN_FOUND AND CGAL_FOUND)
  add_executable(trailbvh_oracle_tests test_oracles.cpp)
  target_link_libraries(trailbvh_oracle_tests PRIVATE trailbvh CGAL::CGAL PkgConfig::FLANN
                        GTest::gtest_main trailbvh_warnings)
  gtest_discover_tests(trailbvh_oracle_tests DISCOVERY_TIMEOUT 60)
else()
  message(WARNING "trailbvh: FLANN or CGAL not found, the oracle tests are not built")
endif()

if(TARGET photon_demo)
  add_executable(trailbvh_photon_tests test_photon.cpp)
  target_link_libraries(trailbvh_photon_tests PRIVATE trailbvh_photon GTest::gtest_main trailbvh_warnings)
  target_compile_definitions(trailbvh_photon_tests PRIVATE TRAILBVH_PHOTON_DEMO="$<TARGET_FILE:photon_demo>")
  gtest_discover_tests(trailbvh_photon_tests DISCOVERY_TIMEOUT 60)
endif()
