// libFuzzer target for one reader: the input is written to a file with the target's extension and
// read the way the CLI reads it. trailbvh::Error (IoError, InvalidInput) is the expected answer to
// a bad file; a crash, a hang, a leak, an unbounded allocation or any other exception is a finding.
// Built once per format (TRAILBVH_FUZZ_KIND: 0 mesh, 1 points, 2 rays CSV; TRAILBVH_FUZZ_EXT).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "appkit.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/io/mesh_io.hpp"
#include "trailbvh/io/point_io.hpp"

namespace {

const std::filesystem::path& input_path() {
  static const std::filesystem::path p =
      std::filesystem::temp_directory_path() / ("trailbvh_fuzz_" + std::to_string(::getpid()) + TRAILBVH_FUZZ_EXT);
  return p;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  {
    std::ofstream out(input_path(), std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  try {
#if TRAILBVH_FUZZ_KIND == 0
    (void)trailbvh::io::load_mesh(input_path());
#elif TRAILBVH_FUZZ_KIND == 1
    (void)trailbvh::app::read_points(input_path(), size % 2 == 0);
#else
    (void)trailbvh::app::read_rays_csv(input_path());
#endif
  } catch (const trailbvh::Error&) {
    // the expected answer to a malformed file
  }
  return 0;
}
