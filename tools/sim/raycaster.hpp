// RayCaster: nearest intersection of rays with a World's static scene.
//
// Acceleration structure: the district is 2.5-D (everything stands on the
// ground and is much wider than tall overall), so a uniform 2-D grid over
// x-y walked with a 3-D-DDA in the plane (Amanatides & Woo 1987, "A fast
// voxel traversal algorithm") is simpler and faster than a BVH here. Each cell
// stores the indices of the primitives whose bounds overlap it, the highest z
// of those primitives, and the terrain's bilinear patch (with its z range).
// A cell is skipped when the ray's z range across it is above everything in
// it; traversal stops at the first cell whose exit distance is beyond the best
// hit found so far (hits are exact: analytic ray-box slab test, ray-cylinder,
// ray-ellipsoid, and ray-bilinear-patch as a quadratic per cell).
//
// Materials (Primitive::extinction_per_m, transmittance): a permeable volume
// (foliage) returns from an exponentially distributed depth inside its chord
// or lets the ray through: Beer-Lambert extinction in a turbid medium, as
// for light in plant canopies (Monsi & Saeki 1953) and lidar in voxelised
// crowns (Béland et al. 2011, Agric. For. Meteorol. 151). Glass lets a share
// of the rays through. Each primitive's draw is a pure function of (ray key, primitive
// id), so the nearest of all candidate returns is the ray's return whatever
// order the primitives are tested in: a ray that passes a hedge goes on to
// the facade behind it, the ground, another crown. Foliage returns are moved
// along the ray by a smooth wind field (sway), a function of the return's
// position and the ray's time.
//
// Thread safety: a built RayCaster is immutable; `cast` is const, allocates
// nothing and may be called from any number of threads at once.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <vector>

#include "tools/sim/world.hpp"

namespace fleetmap::sim {

// Id reported for hits on the terrain (which is not a Primitive).
constexpr std::uint32_t kTerrainId = std::numeric_limits<std::uint32_t>::max();

struct RayHit {
  bool hit = false;
  double range_m = 0.0;                               // along the unit direction
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();  // map frame
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // unit, facing the ray
  double cos_incidence = 1.0;                         // |dot(normal, -direction)|
  std::uint32_t primitive_id = kTerrainId;
  SurfaceClass surface = SurfaceClass::kRoad;
  float reflectivity = 0.0f;  // of this return (foliage: drawn per return around the primitive's)
  bool permeable = false;     // returned from inside a permeable volume
};

// What a ray's random draws and its foliage sway depend on. `key` must be
// unique per ray under the run's seed (ray_context() derives one); `time_s`
// is the ray's firing time.
struct RayContext {
  std::uint64_t key = 0;
  double time_s = 0.0;
};
RayContext ray_context(std::uint64_t seed, std::uint64_t ray_index, double time_s);

// Wind moving foliage: a sum of `waves` horizontal travelling waves
// (displacement along the wave's direction), peak displacement at most
// `amplitude_m`; periods and wavelengths are drawn from the given ranges
// with the world's seed.
struct FoliageSwayConfig {
  double amplitude_m = 0.03;
  double period_min_s = 2.0;
  double period_max_s = 6.0;
  double wavelength_min_m = 10.0;
  double wavelength_max_m = 40.0;
  int waves = 3;
};

struct RayCasterConfig {
  double cell_m = 2.0;              // grid cell edge (~ a facade bay); also the terrain's bilinear cell
  float road_reflectivity = 0.12f;  // asphalt
  FoliageSwayConfig sway;
  // Foliage returns: reflectivity uniform in primitive's * [1 - s, 1 + s];
  // normal the reverse ray direction tilted by N(0, normal_tilt) per axis.
  double foliage_reflectivity_spread = 0.33;
  double foliage_normal_tilt = 0.5;
};

class RayCaster {
 public:
  static Result<RayCaster> build(const World& world, const RayCasterConfig& config = {});

  // Builds the grid over world.bounds. The World is copied in the parts it
  // needs (primitives, terrain samples): the RayCaster does not refer to it.
  // kInvalidArgument also for a bad material (negative or non-finite
  // extinction, a permeable cylinder, transmittance outside [0, 1]).

  // Nearest return along origin + t * direction, 0 < t <= max_range_m,
  // against the static scene (materials as above, drawn from `ray`) and
  // `dynamic` (moving actors at the ray's time, solid, tested one by one:
  // there are only a few near a sensor). `direction` must be unit.
  RayHit cast(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& direction, double max_range_m,
              const RayContext& ray, const Primitive* dynamic = nullptr, std::size_t dynamic_count = 0) const;

  // Reference for tests: every primitive and the whole terrain, no grid.
  RayHit cast_brute_force(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& direction, double max_range_m,
                          const RayContext& ray) const;

  // Foliage displacement by the wind at a point and time (sway).
  Eigen::Vector3d sway_displacement(const Eigen::Vector3d& point_m, double time_s) const;

  // Bilinear terrain surface the rays see (within ~1 mm of TerrainModel).
  double terrain_surface_height(double x_m, double y_m) const;

  std::size_t primitive_count() const { return primitives_.size(); }
  std::size_t cell_count() const { return static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_); }
  double mean_primitives_per_cell() const;

 private:
  RayCaster() = default;
  // A primitive with its yaw's sin/cos precomputed (the hot loop rotates rays).
  struct PreparedPrimitive {
    Primitive primitive;
    double cos_yaw = 1.0;
    double sin_yaw = 0.0;
    bool plain = true;  // solid and opaque: the exact test only (the hot path)
  };
  struct SwayWave {
    double kx = 0.0, ky = 0.0, omega = 0.0, phase = 0.0;
    double ux = 0.0, uy = 0.0, amplitude = 0.0;
  };
  struct Cell {
    std::uint32_t first = 0;  // into cell_items_
    std::uint32_t count = 0;
    double prim_z_min = std::numeric_limits<double>::infinity();
    double prim_z_max = -std::numeric_limits<double>::infinity();
    double ground_z_min = 0.0;
    double ground_z_max = 0.0;
  };

  // First crossing of the terrain patch of cell (ix, iy) from above in [t0, t1].
  bool hit_terrain_cell(int ix, int iy, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t0, double t1,
                        double& t_hit, Eigen::Vector3d& normal) const;
  // A static primitive's return for this ray in (0, t_max], materials included.
  bool hit_material(const PreparedPrimitive& pp, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                    const RayContext& ray, double t_max, double& t_hit, Eigen::Vector3d& normal) const;
  void fill_hit(RayHit& hit, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t,
                const Eigen::Vector3d& normal, const Primitive* p, const RayContext& ray) const;

  RayCasterConfig config_;
  double origin_x_ = 0.0, origin_y_ = 0.0;  // grid's min corner
  int nx_ = 0, ny_ = 0;
  double z_top_ = 0.0;  // above every primitive: upward rays past it are done
  std::vector<Cell> cells_;
  std::vector<std::uint32_t> cell_items_;
  std::vector<PreparedPrimitive> primitives_;
  std::vector<float> terrain_;  // (nx_+1) x (ny_+1) corner heights
  std::vector<SwayWave> sway_;
};

// Exact ray-primitive intersection for one primitive (used by the grid, by
// brute force and by tests). Writes the entry distance and outward normal of
// the first surface crossing in (t_min, t_max]; false when there is none.
bool intersect_primitive(const Primitive& p, const Eigen::Vector3d& origin_m, const Eigen::Vector3d& direction,
                         double t_min, double t_max, double& t_hit, Eigen::Vector3d& normal);

}  // namespace fleetmap::sim
