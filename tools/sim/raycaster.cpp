#include "tools/sim/raycaster.hpp"

#include <algorithm>
#include <cmath>

#include "tools/sim/random.hpp"

namespace fleetmap::sim {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kTwoPi = 6.283185307179586;

// A ray's draws for one primitive: distinct counters per (primitive, stream).
enum MaterialStream : std::uint64_t {
  kFoliageDepth = 0,
  kGlassPass = 1,
  kFoliageReflectivity = 2,
  kFoliageNormalX = 3,
  kFoliageNormalY = 4,
  kFoliageNormalZ = 5,
};
double material_draw(const RayContext& ray, std::uint32_t primitive_id, MaterialStream stream) {
  return hash_uniform01(ray.key, (static_cast<std::uint64_t>(primitive_id) << 3) | stream);
}

// Ray in a primitive's local frame (centre at the origin, yaw undone).
struct LocalRay {
  Eigen::Vector3d o;
  Eigen::Vector3d d;
};

LocalRay to_local(const Primitive& p, double cos_yaw, double sin_yaw, const Eigen::Vector3d& o,
                  const Eigen::Vector3d& d) {
  const Eigen::Vector3d r = o - p.center_m;
  LocalRay l;
  l.o = {cos_yaw * r.x() + sin_yaw * r.y(), -sin_yaw * r.x() + cos_yaw * r.y(), r.z()};
  l.d = {cos_yaw * d.x() + sin_yaw * d.y(), -sin_yaw * d.x() + cos_yaw * d.y(), d.z()};
  return l;
}

Eigen::Vector3d to_world_dir(double cos_yaw, double sin_yaw, const Eigen::Vector3d& n) {
  return {cos_yaw * n.x() - sin_yaw * n.y(), sin_yaw * n.x() + cos_yaw * n.y(), n.z()};
}

// Slab test (Kay & Kajiya 1986): the stretch [t_near, t_far] of the line
// inside the box, and the axis of the face it enters through (-1: none).
bool box_slabs(const LocalRay& r, const Eigen::Vector3d& h, double& t_near, double& t_far, int& axis) {
  t_near = -kInf;
  t_far = kInf;
  axis = -1;
  for (int a = 0; a < 3; ++a) {
    const double o = r.o[a], d = r.d[a];
    if (std::abs(d) < 1e-15) {
      if (o < -h[a] || o > h[a]) return false;
      continue;
    }
    const double inv = 1.0 / d;
    double t0 = (-h[a] - o) * inv, t1 = (h[a] - o) * inv;
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > t_near) {
      t_near = t0;
      axis = a;
    }
    t_far = std::min(t_far, t1);
    if (t_near > t_far) return false;
  }
  return true;
}

// A ray starting inside the box sees nothing of it: sensors are never inside
// solids, and this keeps a ray leaving a surface from hitting that surface again.
bool intersect_box_local(const LocalRay& r, const Eigen::Vector3d& h, double t_min, double t_max, double& t_hit,
                         Eigen::Vector3d& n_local) {
  double t_near, t_far;
  int axis;
  if (!box_slabs(r, h, t_near, t_far, axis)) return false;
  if (axis < 0 || t_near <= t_min || t_near > t_max) return false;
  t_hit = t_near;
  n_local = Eigen::Vector3d::Zero();
  n_local[axis] = r.d[axis] > 0.0 ? -1.0 : 1.0;
  return true;
}

// Vertical cylinder: side as a 2-D circle, caps as planes.
bool intersect_cylinder_local(const LocalRay& r, double radius, double hz, double t_min, double t_max, double& t_hit,
                              Eigen::Vector3d& n_local) {
  const double r2 = radius * radius;
  const double ox = r.o.x(), oy = r.o.y(), oz = r.o.z();
  const double dx = r.d.x(), dy = r.d.y(), dz = r.d.z();
  if (ox * ox + oy * oy <= r2 && std::abs(oz) <= hz) return false;  // inside
  double best = kInf;
  const double a = dx * dx + dy * dy;
  if (a > 1e-18) {
    const double b = ox * dx + oy * dy;
    const double c = ox * ox + oy * oy - r2;
    const double disc = b * b - a * c;
    if (disc >= 0.0) {
      const double t = (-b - std::sqrt(disc)) / a;
      if (t > t_min && t <= t_max) {
        const double z = oz + dz * t;
        if (z >= -hz && z <= hz) {
          best = t;
          n_local = Eigen::Vector3d((ox + dx * t) / radius, (oy + dy * t) / radius, 0.0);
        }
      }
    }
  }
  if (std::abs(dz) > 1e-15) {
    const double cap = dz > 0.0 ? -hz : hz;  // the cap a ray can enter through
    const double t = (cap - oz) / dz;
    if (t > t_min && t <= t_max && t < best) {
      const double x = ox + dx * t, y = oy + dy * t;
      if (x * x + y * y <= r2) {
        best = t;
        n_local = Eigen::Vector3d(0.0, 0.0, dz > 0.0 ? -1.0 : 1.0);
      }
    }
  }
  if (best == kInf) return false;
  t_hit = best;
  return true;
}

// Ellipsoid: scale to the unit sphere, solve the quadratic there (t is
// unchanged by the scaling), normal from the implicit function's gradient.
bool intersect_ellipsoid_local(const LocalRay& r, const Eigen::Vector3d& semi, double t_min, double t_max,
                               double& t_hit, Eigen::Vector3d& n_local) {
  const Eigen::Vector3d inv = semi.cwiseInverse();
  const Eigen::Vector3d o = r.o.cwiseProduct(inv);
  const Eigen::Vector3d d = r.d.cwiseProduct(inv);
  const double c = o.squaredNorm() - 1.0;
  if (c <= 0.0) return false;  // inside
  const double a = d.squaredNorm();
  const double b = o.dot(d);
  const double disc = b * b - a * c;
  if (disc < 0.0 || b >= 0.0) return false;  // misses, or moving away
  const double t = (-b - std::sqrt(disc)) / a;
  if (t <= t_min || t > t_max) return false;
  t_hit = t;
  const Eigen::Vector3d p = r.o + r.d * t;
  n_local = p.cwiseProduct(inv).cwiseProduct(inv).normalized();
  return true;
}

// Entry and exit of the line through a box or ellipsoid (local frame).
bool chord_local(const Primitive& p, const LocalRay& r, double& t_near, double& t_far) {
  if (p.shape == PrimitiveShape::kBox) {
    int axis;
    return box_slabs(r, p.half_extent_m, t_near, t_far, axis);
  }
  if (p.shape == PrimitiveShape::kEllipsoid) {
    const Eigen::Vector3d inv = p.half_extent_m.cwiseInverse();
    const Eigen::Vector3d o = r.o.cwiseProduct(inv);
    const Eigen::Vector3d d = r.d.cwiseProduct(inv);
    const double a = d.squaredNorm();
    const double b = o.dot(d);
    const double c = o.squaredNorm() - 1.0;
    const double disc = b * b - a * c;
    if (disc <= 0.0) return false;
    const double sq = std::sqrt(disc);
    t_near = (-b - sq) / a;
    t_far = (-b + sq) / a;
    return true;
  }
  return false;
}

bool intersect_prepared(const Primitive& p, double cos_yaw, double sin_yaw, const Eigen::Vector3d& o,
                        const Eigen::Vector3d& d, double t_min, double t_max, double& t_hit, Eigen::Vector3d& normal) {
  const LocalRay r = to_local(p, cos_yaw, sin_yaw, o, d);
  Eigen::Vector3d n_local;
  bool ok = false;
  switch (p.shape) {
    case PrimitiveShape::kBox: ok = intersect_box_local(r, p.half_extent_m, t_min, t_max, t_hit, n_local); break;
    case PrimitiveShape::kCylinder:
      ok = intersect_cylinder_local(r, p.half_extent_m.x(), p.half_extent_m.z(), t_min, t_max, t_hit, n_local);
      break;
    case PrimitiveShape::kEllipsoid:
      ok = intersect_ellipsoid_local(r, p.half_extent_m, t_min, t_max, t_hit, n_local);
      break;
  }
  if (ok) normal = to_world_dir(cos_yaw, sin_yaw, n_local);
  return ok;
}

}  // namespace

bool intersect_primitive(const Primitive& p, const Eigen::Vector3d& origin_m, const Eigen::Vector3d& direction,
                         double t_min, double t_max, double& t_hit, Eigen::Vector3d& normal) {
  return intersect_prepared(p, std::cos(p.yaw_rad), std::sin(p.yaw_rad), origin_m, direction, t_min, t_max, t_hit,
                            normal);
}

RayContext ray_context(std::uint64_t seed, std::uint64_t ray_index, double time_s) {
  return {derive_seed(seed, ray_index), time_s};
}

Result<RayCaster> RayCaster::build(const World& world, const RayCasterConfig& config) {
  if (!(config.cell_m >= 0.25 && config.cell_m <= 50.0))
    return InvalidArgument("ray caster: cell_m must be in [0.25, 50]");
  const FoliageSwayConfig& sw = config.sway;
  if (!(sw.amplitude_m >= 0.0 && sw.amplitude_m <= 1.0))
    return InvalidArgument("ray caster: sway amplitude_m must be in [0, 1]");
  if (!(sw.period_min_s > 0.0 && sw.period_max_s >= sw.period_min_s && sw.period_max_s < 1e6))
    return InvalidArgument("ray caster: sway periods must be positive and ordered");
  if (!(sw.wavelength_min_m > 0.0 && sw.wavelength_max_m >= sw.wavelength_min_m && sw.wavelength_max_m < 1e6))
    return InvalidArgument("ray caster: sway wavelengths must be positive and ordered");
  if (sw.waves < 0 || sw.waves > 16) return InvalidArgument("ray caster: sway waves must be in [0, 16]");
  if (!(config.foliage_reflectivity_spread >= 0.0 && config.foliage_reflectivity_spread <= 1.0))
    return InvalidArgument("ray caster: foliage_reflectivity_spread must be in [0, 1]");
  if (!(config.foliage_normal_tilt >= 0.0 && config.foliage_normal_tilt <= 10.0))
    return InvalidArgument("ray caster: foliage_normal_tilt must be in [0, 10]");
  for (const Primitive& p : world.primitives) {
    if (!(std::isfinite(p.extinction_per_m) && p.extinction_per_m >= 0.0f))
      return InvalidArgument("ray caster: primitive " + std::to_string(p.id) + " has a bad extinction_per_m");
    if (!(p.transmittance >= 0.0f && p.transmittance <= 1.0f))
      return InvalidArgument("ray caster: primitive " + std::to_string(p.id) + " has transmittance outside [0, 1]");
    if (p.is_permeable() && (p.shape == PrimitiveShape::kCylinder || p.transmittance > 0.0f))
      return InvalidArgument("ray caster: primitive " + std::to_string(p.id) +
                             ": only boxes and ellipsoids can be permeable, and not also transmissive");
  }
  const Aabb& b = world.bounds;
  if (!(b.max_m.x() > b.min_m.x() && b.max_m.y() > b.min_m.y()) || !b.min_m.allFinite() || !b.max_m.allFinite())
    return InvalidArgument("ray caster: world bounds are empty or not finite");
  const double span_x = b.max_m.x() - b.min_m.x(), span_y = b.max_m.y() - b.min_m.y();
  if (span_x / config.cell_m > 20000.0 || span_y / config.cell_m > 20000.0)
    return InvalidArgument("ray caster: world too large for the cell size (> 20000 cells per axis)");
  for (const TerrainModel::Wave& w : world.terrain.waves) {
    const double k = std::hypot(w.kx, w.ky);
    if (k > 0.0 && 2.0 * 3.14159265358979323846 / k < 10.0 * config.cell_m)
      return InvalidArgument(
          "ray caster: terrain wavelength shorter than 10 grid cells; bilinear patches would be coarse");
  }

  RayCaster rc;
  rc.config_ = config;
  rc.origin_x_ = b.min_m.x();
  rc.origin_y_ = b.min_m.y();
  rc.nx_ = static_cast<int>(std::ceil(span_x / config.cell_m));
  rc.ny_ = static_cast<int>(std::ceil(span_y / config.cell_m));
  const auto nx = static_cast<std::size_t>(rc.nx_), ny = static_cast<std::size_t>(rc.ny_);
  rc.cells_.assign(nx * ny, Cell{});

  rc.primitives_.reserve(world.primitives.size());
  double z_top = -kInf;
  for (const Primitive& p : world.primitives) {
    rc.primitives_.push_back(
        {p, std::cos(p.yaw_rad), std::sin(p.yaw_rad), !p.is_permeable() && p.transmittance == 0.0f});
  }
  // The wind: seeded by the world, so every run and the survey share it.
  Rng wind(derive_seed(world.config.seed, 0x77696e64ULL));  // "wind"
  for (int k = 0; k < sw.waves; ++k) {
    SwayWave w;
    const double dir = wind.uniform(0.0, kTwoPi);
    const double lambda = wind.uniform(sw.wavelength_min_m, sw.wavelength_max_m);
    const double period = wind.uniform(sw.period_min_s, sw.period_max_s);
    w.ux = std::cos(dir);
    w.uy = std::sin(dir);
    w.kx = kTwoPi / lambda * w.ux;
    w.ky = kTwoPi / lambda * w.uy;
    w.omega = kTwoPi / period;
    w.phase = wind.uniform(0.0, kTwoPi);
    w.amplitude = sw.amplitude_m / sw.waves;
    rc.sway_.push_back(w);
  }

  // Cells a primitive's bounds overlap, clamped to the grid.
  auto cell_range = [&](const Aabb& a, int& x0, int& x1, int& y0, int& y1) {
    x0 = std::clamp(static_cast<int>(std::floor((a.min_m.x() - rc.origin_x_) / config.cell_m)), 0, rc.nx_ - 1);
    x1 = std::clamp(static_cast<int>(std::floor((a.max_m.x() - rc.origin_x_) / config.cell_m)), 0, rc.nx_ - 1);
    y0 = std::clamp(static_cast<int>(std::floor((a.min_m.y() - rc.origin_y_) / config.cell_m)), 0, rc.ny_ - 1);
    y1 = std::clamp(static_cast<int>(std::floor((a.max_m.y() - rc.origin_y_) / config.cell_m)), 0, rc.ny_ - 1);
  };
  // Compressed rows: count, prefix-sum, fill (no per-cell vectors).
  std::vector<std::uint32_t> counts(nx * ny, 0);
  for (const PreparedPrimitive& pp : rc.primitives_) {
    const Aabb a = primitive_bounds(pp.primitive);
    z_top = std::max(z_top, a.max_m.z());
    int x0, x1, y0, y1;
    cell_range(a, x0, x1, y0, y1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        Cell& c = rc.cells_[static_cast<std::size_t>(y) * nx + static_cast<std::size_t>(x)];
        ++counts[static_cast<std::size_t>(y) * nx + static_cast<std::size_t>(x)];
        c.prim_z_min = std::min(c.prim_z_min, a.min_m.z());
        c.prim_z_max = std::max(c.prim_z_max, a.max_m.z());
      }
  }
  std::uint64_t total = 0;
  for (std::size_t k = 0; k < counts.size(); ++k) {
    rc.cells_[k].first = static_cast<std::uint32_t>(total);
    total += counts[k];
  }
  if (total > 0xffffffffULL) return InvalidArgument("ray caster: too many primitive-cell overlaps");
  rc.cell_items_.resize(static_cast<std::size_t>(total));
  for (std::uint32_t i = 0; i < rc.primitives_.size(); ++i) {
    const Aabb a = primitive_bounds(rc.primitives_[i].primitive);
    int x0, x1, y0, y1;
    cell_range(a, x0, x1, y0, y1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        Cell& c = rc.cells_[static_cast<std::size_t>(y) * nx + static_cast<std::size_t>(x)];
        rc.cell_items_[c.first + c.count++] = i;
      }
  }

  // Terrain heights at cell corners; each cell keeps its patch's z range
  // (a bilinear patch's extremes are at its corners).
  rc.terrain_.resize((nx + 1) * (ny + 1));
  double ground_max = -kInf;
  for (std::size_t y = 0; y <= ny; ++y)
    for (std::size_t x = 0; x <= nx; ++x) {
      const double h = world.terrain.height(rc.origin_x_ + static_cast<double>(x) * config.cell_m,
                                            rc.origin_y_ + static_cast<double>(y) * config.cell_m);
      rc.terrain_[y * (nx + 1) + x] = static_cast<float>(h);
      ground_max = std::max(ground_max, h);
    }
  for (std::size_t y = 0; y < ny; ++y)
    for (std::size_t x = 0; x < nx; ++x) {
      const float h00 = rc.terrain_[y * (nx + 1) + x], h10 = rc.terrain_[y * (nx + 1) + x + 1];
      const float h01 = rc.terrain_[(y + 1) * (nx + 1) + x], h11 = rc.terrain_[(y + 1) * (nx + 1) + x + 1];
      Cell& c = rc.cells_[y * nx + x];
      c.ground_z_min = std::min(std::min(h00, h10), std::min(h01, h11));
      c.ground_z_max = std::max(std::max(h00, h10), std::max(h01, h11));
    }
  rc.z_top_ = std::max(z_top, ground_max) + 1e-3;
  return rc;
}

double RayCaster::mean_primitives_per_cell() const {
  return cells_.empty() ? 0.0 : static_cast<double>(cell_items_.size()) / static_cast<double>(cells_.size());
}

double RayCaster::terrain_surface_height(double x_m, double y_m) const {
  const double fx = (x_m - origin_x_) / config_.cell_m, fy = (y_m - origin_y_) / config_.cell_m;
  const int ix = std::clamp(static_cast<int>(std::floor(fx)), 0, nx_ - 1);
  const int iy = std::clamp(static_cast<int>(std::floor(fy)), 0, ny_ - 1);
  const double u = fx - ix, v = fy - iy;
  const auto stride = static_cast<std::size_t>(nx_ + 1);
  const auto base = static_cast<std::size_t>(iy) * stride + static_cast<std::size_t>(ix);
  const double h00 = terrain_[base], h10 = terrain_[base + 1], h01 = terrain_[base + stride],
               h11 = terrain_[base + stride + 1];
  return h00 * (1 - u) * (1 - v) + h10 * u * (1 - v) + h01 * (1 - u) * v + h11 * u * v;
}

// The patch is h(u, v) = A + B u + C v + D u v over the unit cell; along the
// ray u, v are linear in t, so f(t) = z(t) - h(t) is a quadratic q2 t^2 + q1 t + q0.
// The first root in [t0, t1] entered from above (f >= 0 before it) is the hit.
bool RayCaster::hit_terrain_cell(int ix, int iy, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t0,
                                 double t1, double& t_hit, Eigen::Vector3d& normal) const {
  const auto stride = static_cast<std::size_t>(nx_ + 1);
  const auto base = static_cast<std::size_t>(iy) * stride + static_cast<std::size_t>(ix);
  const double h00 = terrain_[base], h10 = terrain_[base + 1], h01 = terrain_[base + stride],
               h11 = terrain_[base + stride + 1];
  const double A = h00, B = h10 - h00, C = h01 - h00, D = h00 - h10 - h01 + h11;
  const double inv_cell = 1.0 / config_.cell_m;
  const double u0 = (o.x() - (origin_x_ + ix * config_.cell_m)) * inv_cell;
  const double v0 = (o.y() - (origin_y_ + iy * config_.cell_m)) * inv_cell;
  const double du = d.x() * inv_cell, dv = d.y() * inv_cell;
  const double q0 = o.z() - A - B * u0 - C * v0 - D * u0 * v0;
  const double q1 = d.z() - B * du - C * dv - D * (u0 * dv + v0 * du);
  const double q2 = -D * du * dv;
  auto f = [&](double t) { return (q2 * t + q1) * t + q0; };
  const double f0 = f(t0);
  if (f0 < 0.0) return false;  // starts below this patch: not a crossing from above
  double t_end = t1;
  if (f(t1) >= 0.0) {
    // No sign change at the ends; a dip below between them needs the vertex.
    if (q2 <= 0.0) return false;
    const double tv = -q1 / (2.0 * q2);
    if (tv <= t0 || tv >= t1 || f(tv) >= 0.0) return false;
    t_end = tv;
  }
  // Exactly one root in [t0, t_end]: solve, guarded by bisection fallback.
  double t;
  if (std::abs(q2) < 1e-12) {
    if (q1 == 0.0) return false;
    t = -q0 / q1;
  } else {
    const double disc = q1 * q1 - 4.0 * q2 * q0;
    if (disc < 0.0) return false;
    const double sq = std::sqrt(disc);
    // Numerically stable pair of roots.
    const double qq = -0.5 * (q1 + (q1 >= 0.0 ? sq : -sq));
    const double ra = qq / q2, rb = qq != 0.0 ? q0 / qq : ra;
    const double lo = std::min(ra, rb), hi = std::max(ra, rb);
    t = (lo >= t0 - 1e-9 && lo <= t_end + 1e-9) ? lo : hi;
  }
  if (!(t >= t0 - 1e-9 && t <= t_end + 1e-9)) return false;
  t = std::clamp(t, t0, t_end);
  t_hit = t;
  const double u = u0 + du * t, v = v0 + dv * t;
  const double hx = (B + D * v) * inv_cell, hy = (C + D * u) * inv_cell;
  normal = Eigen::Vector3d(-hx, -hy, 1.0).normalized();
  return true;
}

Eigen::Vector3d RayCaster::sway_displacement(const Eigen::Vector3d& p, double t) const {
  double x = 0.0, y = 0.0;
  for (const SwayWave& w : sway_) {
    const double s = w.amplitude * std::sin(w.kx * p.x() + w.ky * p.y() - w.omega * t + w.phase);
    x += s * w.ux;
    y += s * w.uy;
  }
  return {x, y, 0.0};
}

bool RayCaster::hit_material(const PreparedPrimitive& pp, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                             const RayContext& ray, double t_max, double& t_hit, Eigen::Vector3d& normal) const {
  const Primitive& p = pp.primitive;
  if (p.is_permeable()) {
    double t_near, t_far;
    if (!chord_local(p, to_local(p, pp.cos_yaw, pp.sin_yaw, o, d), t_near, t_far)) return false;
    const double t_enter = std::max(t_near, 0.0);
    if (t_far <= t_enter || t_enter >= t_max) return false;
    // Depth of the first interaction: exponential with rate sigma (Beer-Lambert).
    const double u = material_draw(ray, p.id, kFoliageDepth);
    const double t = t_enter - std::log1p(-u) / static_cast<double>(p.extinction_per_m);
    if (!(t > 0.0 && t < t_far && t <= t_max)) return false;  // passes through
    t_hit = t;
    normal = -d;  // tilted in fill_hit
    return true;
  }
  if (!intersect_prepared(p, pp.cos_yaw, pp.sin_yaw, o, d, 0.0, t_max, t_hit, normal)) return false;
  return !(p.transmittance > 0.0f && material_draw(ray, p.id, kGlassPass) < static_cast<double>(p.transmittance));
}

void RayCaster::fill_hit(RayHit& hit, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t,
                         const Eigen::Vector3d& normal_in, const Primitive* p, const RayContext& ray) const {
  hit.hit = true;
  Eigen::Vector3d normal = normal_in;
  if (p && p->is_permeable()) {
    // A leaf at a random orientation facing the ray, at a place the wind moved.
    const double tilt = config_.foliage_normal_tilt;
    const Eigen::Vector3d jitter(2.0 * material_draw(ray, p->id, kFoliageNormalX) - 1.0,
                                 2.0 * material_draw(ray, p->id, kFoliageNormalY) - 1.0,
                                 2.0 * material_draw(ray, p->id, kFoliageNormalZ) - 1.0);
    normal = (-d + tilt * jitter).normalized();
    if (!(normal.dot(-d) > 0.05)) normal = -d;
    t = std::max(1e-6, t + sway_displacement(o + d * t, ray.time_s).dot(d));
  }
  hit.range_m = t;
  hit.point_m = o + d * t;
  const double c = normal.dot(d);
  hit.normal = c > 0.0 ? Eigen::Vector3d(-normal) : normal;
  hit.cos_incidence = std::min(1.0, std::abs(c));
  if (p) {
    hit.primitive_id = p->id;
    hit.surface = p->surface;
    hit.reflectivity = p->reflectivity;
    if (p->is_permeable()) {
      hit.permeable = true;
      const double spread = config_.foliage_reflectivity_spread;
      const double f = 1.0 + spread * (2.0 * material_draw(ray, p->id, kFoliageReflectivity) - 1.0);
      hit.reflectivity = static_cast<float>(std::clamp(static_cast<double>(p->reflectivity) * f, 0.0, 1.0));
    }
  } else {
    hit.primitive_id = kTerrainId;
    hit.surface = SurfaceClass::kRoad;
    hit.reflectivity = config_.road_reflectivity;
  }
}

RayHit RayCaster::cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_range_m, const RayContext& ray,
                       const Primitive* dynamic, std::size_t dynamic_count) const {
  RayHit hit;
  double best_t = max_range_m;
  const Primitive* best_p = nullptr;
  Eigen::Vector3d best_n = Eigen::Vector3d::UnitZ();
  bool found = false;
  double t_hit;
  Eigen::Vector3d n;

  for (std::size_t k = 0; k < dynamic_count; ++k) {
    if (intersect_primitive(dynamic[k], o, d, 0.0, best_t, t_hit, n)) {
      best_t = t_hit;
      best_p = &dynamic[k];
      best_n = n;
      found = true;
    }
  }

  // Clip the ray to the grid's x-y rectangle.
  const double cell = config_.cell_m;
  const double gx1 = origin_x_ + nx_ * cell, gy1 = origin_y_ + ny_ * cell;
  double t_in = 0.0, t_out = best_t;
  auto clip = [&](double oc, double dc, double lo, double hi) {
    if (std::abs(dc) < 1e-15) return oc >= lo && oc <= hi;
    double a = (lo - oc) / dc, b = (hi - oc) / dc;
    if (a > b) std::swap(a, b);
    t_in = std::max(t_in, a);
    t_out = std::min(t_out, b);
    return t_in <= t_out;
  };
  if (clip(o.x(), d.x(), origin_x_, gx1) && clip(o.y(), d.y(), origin_y_, gy1)) {
    // 2-D DDA (Amanatides & Woo 1987) from t_in.
    const double px = o.x() + d.x() * t_in - origin_x_, py = o.y() + d.y() * t_in - origin_y_;
    int ix = std::clamp(static_cast<int>(std::floor(px / cell)), 0, nx_ - 1);
    int iy = std::clamp(static_cast<int>(std::floor(py / cell)), 0, ny_ - 1);
    const int step_x = d.x() > 0.0 ? 1 : -1, step_y = d.y() > 0.0 ? 1 : -1;
    const double adx = std::abs(d.x()), ady = std::abs(d.y());
    const double delta_x = adx > 1e-15 ? cell / adx : kInf, delta_y = ady > 1e-15 ? cell / ady : kInf;
    double next_x = adx > 1e-15 ? (origin_x_ + (ix + (step_x > 0 ? 1 : 0)) * cell - o.x()) / d.x() : kInf;
    double next_y = ady > 1e-15 ? (origin_y_ + (iy + (step_y > 0 ? 1 : 0)) * cell - o.y()) / d.y() : kInf;
    double t_cur = t_in;
    const auto nx = static_cast<std::size_t>(nx_);
    for (;;) {
      const double t_exit = std::min(std::min(next_x, next_y), t_out);
      const double t_seg_end = std::min(t_exit, best_t);
      const double za = o.z() + d.z() * t_cur, zb = o.z() + d.z() * t_seg_end;
      const double z_lo = std::min(za, zb), z_hi = std::max(za, zb);
      const Cell& c = cells_[static_cast<std::size_t>(iy) * nx + static_cast<std::size_t>(ix)];
      if (c.count > 0 && z_lo <= c.prim_z_max && z_hi >= c.prim_z_min) {
        const std::uint32_t* items = cell_items_.data() + c.first;
        for (std::uint32_t k = 0; k < c.count; ++k) {
          const PreparedPrimitive& pp = primitives_[items[k]];
          if (pp.plain ? intersect_prepared(pp.primitive, pp.cos_yaw, pp.sin_yaw, o, d, 0.0, best_t, t_hit, n)
                       : hit_material(pp, o, d, ray, best_t, t_hit, n)) {
            best_t = t_hit;
            best_p = &pp.primitive;
            best_n = n;
            found = true;
          }
        }
      }
      if (z_lo <= c.ground_z_max) {
        if (hit_terrain_cell(ix, iy, o, d, t_cur, std::min(t_exit, best_t), t_hit, n) && t_hit < best_t) {
          best_t = t_hit;
          best_p = nullptr;
          best_n = n;
          found = true;
        }
      }
      if (best_t <= t_exit) break;               // nothing beyond this cell can be nearer
      if (t_exit >= t_out) break;                // left the grid or the range
      if (d.z() >= 0.0 && z_lo > z_top_) break;  // above everything, climbing
      if (next_x < next_y) {
        ix += step_x;
        t_cur = next_x;
        next_x += delta_x;
        if (ix < 0 || ix >= nx_) break;
      } else {
        iy += step_y;
        t_cur = next_y;
        next_y += delta_y;
        if (iy < 0 || iy >= ny_) break;
      }
    }
  }
  if (found) fill_hit(hit, o, d, best_t, best_n, best_p, ray);
  return hit;
}

RayHit RayCaster::cast_brute_force(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_range_m,
                                   const RayContext& ray) const {
  RayHit hit;
  double best_t = max_range_m;
  const Primitive* best_p = nullptr;
  Eigen::Vector3d best_n = Eigen::Vector3d::UnitZ();
  bool found = false;
  double t_hit;
  Eigen::Vector3d n;
  for (const PreparedPrimitive& pp : primitives_) {
    if (hit_material(pp, o, d, ray, best_t, t_hit, n)) {
      best_t = t_hit;
      best_p = &pp.primitive;
      best_n = n;
      found = true;
    }
  }
  // Every terrain cell the ray's x-y line crosses, by clipping to each cell.
  const double cell = config_.cell_m;
  for (int iy = 0; iy < ny_; ++iy) {
    for (int ix = 0; ix < nx_; ++ix) {
      double t0 = 0.0, t1 = best_t;
      bool inside = true;
      const double lo[2] = {origin_x_ + ix * cell, origin_y_ + iy * cell};
      for (int a = 0; a < 2 && inside; ++a) {
        const double oc = o[a], dc = d[a];
        if (std::abs(dc) < 1e-15) {
          inside = oc >= lo[a] && oc <= lo[a] + cell;
          continue;
        }
        double ta = (lo[a] - oc) / dc, tb = (lo[a] + cell - oc) / dc;
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        inside = t0 <= t1;
      }
      if (!inside) continue;
      if (hit_terrain_cell(ix, iy, o, d, t0, t1, t_hit, n) && t_hit < best_t) {
        best_t = t_hit;
        best_p = nullptr;
        best_n = n;
        found = true;
      }
    }
  }
  if (found) fill_hit(hit, o, d, best_t, best_n, best_p, ray);
  return hit;
}

}  // namespace fleetmap::sim
