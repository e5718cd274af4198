#pragma once
// Errors trailbvh reports. Every bad input gets one of these, with a message naming the problem.
#include <stdexcept>
#include <string>

namespace trailbvh {

/// Base of every exception trailbvh throws.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Bad data or arguments: NaN or infinite coordinates, zero-length ray directions, bad indices, k = 0 ...
class InvalidInput : public Error {
 public:
  using Error::Error;
};

/// A file that is missing, unreadable or malformed. The message names the file.
class IoError : public Error {
 public:
  using Error::Error;
};

}  // namespace trailbvh
