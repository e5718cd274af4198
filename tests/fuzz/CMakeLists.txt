# libFuzzer targets for every reader (TRAILBVH_FUZZ=ON, clang only): one executable per format.
# scripts/quickstart.sh fuzz [seconds] builds and runs them; the test command runs each briefly.
set(_fuzz_targets
  "mesh_obj\;0\;.obj" "mesh_ply\;0\;.ply" "mesh_off\;0\;.off" "mesh_stl\;0\;.stl"
  "points_xyz\;1\;.xyz" "points_ply\;1\;.ply" "points_pcd\;1\;.pcd" "rays_csv\;2\;.csv")
foreach(t IN LISTS _fuzz_targets)
  list(GET t 0 name)
  list(GET t 1 kind)
  list(GET t 2 ext)
  add_executable(fuzz_${name} fuzz_reader.cpp)
  target_compile_definitions(fuzz_${name} PRIVATE TRAILBVH_FUZZ_KIND=${kind} TRAILBVH_FUZZ_EXT="${ext}")
  target_link_libraries(fuzz_${name} PRIVATE trailbvh_appkit)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()
