// VoxelRayWalk: the voxel keys a ray passes, handed to a visitor one by one.
//
// The 3D-DDA of Amanatides & Woo (1987, "A Fast Voxel Traversal Algorithm
// for Ray Tracing") over OctoMap's key space at its finest depth, with
// OctoMap's conventions, so it visits exactly the keys, in the order, that
// OcTree::computeRayKeys(origin, end, ray) lists: the origin's voxel first,
// the end's voxel never, nothing when both lie in one voxel; the walk also
// stops once the next voxel border lies beyond the ray's length (rounding
// can step past the end's voxel). Its arithmetic is that of the documented
// key space (float points, double crossing distances) so the keys are the
// same bit for bit; tests/localizer/voxel_ray_walk_test.cpp checks them
// against computeRayKeys. That assumes no fused multiply-add contraction
// (the build's baseline x86-64 has none); a build for a CPU with FMA would
// need -ffp-contract=off here, and the test would show it.
//
// Why not computeRayKeys: it fills a KeyRay (a 100k-key buffer) that the
// caller then reads back, through a library call per ray; the free-space
// checker looks at every key once, so the walk hands each key straight to
// the caller's test, which inlines, and needs no buffer.
//
// Thread safety: immutable after construction; walk() may run on any
// number of threads at once.
#pragma once

#include <octomap/octomap_types.h>
// After octomap_types.h: OcTreeKey.h uses the integer types and std::vector it includes.
#include <octomap/OcTreeKey.h>

#include <cmath>
#include <cstdint>
#include <limits>

namespace fleetmap {

class VoxelRayWalk {
 public:
  // The key space of an OcTree of this resolution (depth 16).
  explicit VoxelRayWalk(double resolution_m) : resolution_m_(resolution_m), inverse_resolution_(1.0 / resolution_m) {}

  double resolution_m() const { return resolution_m_; }

  // OcTree::coordToKeyChecked: false when the coordinate lies outside the
  // key space (also for NaN and infinities).
  bool key_of(double coordinate, octomap::key_type& key) const {
    const double scaled = std::floor(inverse_resolution_ * coordinate) + kCenter;
    if (!(scaled >= 0.0 && scaled < 2.0 * kCenter)) return false;
    key = static_cast<octomap::key_type>(static_cast<int>(scaled));
    return true;
  }
  bool key_of(double x, double y, double z, octomap::OcTreeKey& key) const {
    return key_of(x, key[0]) && key_of(y, key[1]) && key_of(z, key[2]);
  }
  bool key_of(const octomap::point3d& p, octomap::OcTreeKey& key) const {
    return key_of(static_cast<double>(p.x()), static_cast<double>(p.y()), static_cast<double>(p.z()), key);
  }

  // Calls visit(const octomap::OcTreeKey&) for each key of the ray from
  // origin to end, in order, until visit returns true (stop). False, and
  // no visit, when origin or end lies outside the key space (where
  // computeRayKeys returns false). At most 3 * |end - origin| /
  // resolution + 3 keys.
  template <typename Visit>
  bool walk(const octomap::point3d& origin, const octomap::point3d& end, Visit&& visit) const {
    octomap::OcTreeKey key, end_key;
    if (!key_of(origin, key) || !key_of(end, end_key)) return false;
    if (key == end_key) return true;
    if (visit(static_cast<const octomap::OcTreeKey&>(key))) return true;
    // Direction and length in float, as octomath's Vector3 holds them.
    const float dx = end.x() - origin.x(), dy = end.y() - origin.y(), dz = end.z() - origin.z();
    const float length = static_cast<float>(std::sqrt(static_cast<double>(dx * dx + dy * dy + dz * dz)));
    const float direction[3] = {dx / length, dy / length, dz / length};
    const float start[3] = {origin.x(), origin.y(), origin.z()};
    int step[3];
    double next_border[3];  // ray length at the next voxel border per axis
    double border_gap[3];   // ray length between two borders per axis
    for (int i = 0; i < 3; ++i) {
      step[i] = direction[i] > 0.0f ? 1 : (direction[i] < 0.0f ? -1 : 0);
      if (step[i] == 0) {
        next_border[i] = border_gap[i] = std::numeric_limits<double>::max();
        continue;
      }
      // The voxel's centre plus half a voxel toward the ray, the half voxel rounded to float.
      const double centre = (static_cast<double>(static_cast<int>(key[i]) - kCenter) + 0.5) * resolution_m_;
      const double border = centre + static_cast<double>(static_cast<float>(step[i] * resolution_m_ * 0.5));
      next_border[i] = (border - static_cast<double>(start[i])) / static_cast<double>(direction[i]);
      border_gap[i] = resolution_m_ / static_cast<double>(std::fabs(direction[i]));
    }
    // The loop on scalars (held in registers, where an array indexed by the
    // axis would go through memory on every step).
    octomap::key_type kx = key[0], ky = key[1], kz = key[2];
    double tx = next_border[0], ty = next_border[1], tz = next_border[2];
    const double gx = border_gap[0], gy = border_gap[1], gz = border_gap[2];
    const int sx = step[0], sy = step[1], sz = step[2];
    const double limit = static_cast<double>(length);
    for (;;) {
      // Across the nearest border; ties go to the later axis, as in computeRayKeys.
      if (tx < ty) {
        if (tx < tz) {
          kx = static_cast<octomap::key_type>(kx + sx);
          tx += gx;
        } else {
          kz = static_cast<octomap::key_type>(kz + sz);
          tz += gz;
        }
      } else if (ty < tz) {
        ky = static_cast<octomap::key_type>(ky + sy);
        ty += gy;
      } else {
        kz = static_cast<octomap::key_type>(kz + sz);
        tz += gz;
      }
      if (kx == end_key[0] && ky == end_key[1] && kz == end_key[2]) return true;
      if (std::min(std::min(tx, ty), tz) > limit) return true;
      if (visit(static_cast<const octomap::OcTreeKey&>(octomap::OcTreeKey(kx, ky, kz)))) return true;
    }
  }

 private:
  static constexpr int kCenter = 32768;  // OctoMap's tree_max_val at depth 16
  double resolution_m_;
  double inverse_resolution_;
};

}  // namespace fleetmap
