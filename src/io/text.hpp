#pragma once
// What every reader of src/io needs: a whole file in memory, and a token read as a number.
#include <charconv>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <string_view>

#include "trailbvh/error.hpp"

namespace trailbvh::io::detail {

/// The bytes of the file; IoError "cannot open <what> '<path>'" when it cannot be read.
inline std::string read_whole_file(const std::filesystem::path& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(std::string("cannot open ") + what + " '" + path.string() + "'");
  std::ostringstream s;
  s << in.rdbuf();
  return std::move(s).str();
}

/// Parses all of `token` as a number into v (std::from_chars: locale-independent, no leading
/// '+'; floating point also reads nan and inf). False for an empty token, a bad number or trailing
/// characters.
template <class T>
bool parse_whole(std::string_view token, T& v) {
  const auto r = std::from_chars(token.data(), token.data() + token.size(), v);
  return !token.empty() && r.ec == std::errc() && r.ptr == token.data() + token.size();
}

}  // namespace trailbvh::io::detail
