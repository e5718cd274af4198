# The Python extension module trailbvh._trailbvh (nanobind), built by `pip install .` through
# scikit-build-core (pyproject.toml). Only this target is installed into the wheel.
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT COMMAND_ERROR_IS_FATAL ANY)
find_package(nanobind CONFIG REQUIRED)
nanobind_add_module(_trailbvh NB_STATIC src/module.cpp)
target_link_libraries(_trailbvh PRIVATE trailbvh trailbvh_io trailbvh_warnings)
install(TARGETS _trailbvh LIBRARY DESTINATION trailbvh COMPONENT python)
