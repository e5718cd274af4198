#pragma once
// A pinhole camera: the primary rays of the demo picture, the photon demo and the benchmark.
#include <cmath>
#include <numbers>

#include "trailbvh/geometry/ray.hpp"

namespace trailbvh::scene {

/// A pinhole camera, giving the ray through the centre of each pixel of an image.
class PinholeCamera {
 public:
  /// Looking from eye at target, y up (z up when looking straight up or down), with the given
  /// vertical field of view, for a width x height image.
  PinholeCamera(const Vec3& eye, const Vec3& target, float fov_degrees, int width, int height)
      : eye_(eye), width_(static_cast<float>(width)), height_(static_cast<float>(height)) {
    fwd_ = (target - eye).normalized();
    const Vec3 up_hint = std::abs(fwd_.y()) > 0.99f ? Vec3(0, 0, 1) : Vec3(0, 1, 0);
    right_ = fwd_.cross(up_hint).normalized();
    up_ = right_.cross(fwd_);
    tan_half_ = std::tan(0.5f * fov_degrees * std::numbers::pi_v<float> / 180.0f);
    aspect_ = width_ / height_;
  }

  /// The ray through the centre of pixel (x, y), rows top to bottom.
  [[nodiscard]] Ray ray(int x, int y) const {
    const float sx = (2.0f * (static_cast<float>(x) + 0.5f) / width_ - 1.0f) * tan_half_ * aspect_;
    const float sy = (1.0f - 2.0f * (static_cast<float>(y) + 0.5f) / height_) * tan_half_;
    return Ray(eye_, (fwd_ + sx * right_ + sy * up_).normalized());
  }

 private:
  Vec3 eye_, fwd_, right_, up_;
  float width_, height_, tan_half_, aspect_;
};

}  // namespace trailbvh::scene
