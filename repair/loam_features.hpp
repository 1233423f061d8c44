// LOAM feature extraction (Zhang & Singh, "LOAM: Lidar Odometry and Mapping
// in Real-time", RSS 2014, Section V-A).
//
// Along each ring the smoothness of point i is the paper's Eq. (1):
//     c_i = || sum_{j in S, j != i} (X_j - X_i) || / (|S| * ||X_i||),
// S being the K nearest points on either side of i on the same ring. On a
// plane the differences cancel (c ~ 0); at a corner they add up. For a
// given corner angle c_i is proportional to the ring's angular step (the
// neighbours are d * step apart), so thresholds here are expressed in units
// of the sensor's azimuth step: `c_i / step`, which makes one setting fit a
// VLP-16 at 0.2 deg and an HDL-64E at 0.09 deg alike.
//
// Each ring is split into sectors; in each the points with the largest c
// are edge points and the smallest c planar points, a few per sector so the
// features spread around the sensor. Selecting a point suppresses its ring
// neighbours. As the paper's Fig. 4 explains, points are not eligible when
//  (a) they lie on a surface nearly parallel to the beam (the neighbours on
//      both sides are much further apart than the beam spacing implies), or
//  (b) they sit on the far side of a depth jump: such a point may be hidden
//      from the next viewpoint (an occluded boundary, not a real edge).
// Windows that span a gap in the ring (missing returns) are not eligible
// either.
//
// Output (as in LOAM's odometry): `sharp` and `flat` are the few strongest
// features per sector (the odometry's source), `less_sharp` and
// `less_flat` a superset used as the target of the next scan and as map
// points; `less_flat` is voxel-downsampled (one point per voxel, the one with
// the lowest curvature). Feature points keep their ring and time offset so
// the sweep can be de-skewed afterwards (loam_deskew.hpp).
//
// Points are ordered along each ring by azimuth (sorted, not binned into a
// range image, so no point is lost to a shared bin when azimuths jitter).
// Allocation-free per scan after warm-up (once scans stop growing): every
// buffer is a member reused across calls; `LoamFeatures` keeps its capacity. The per-ring
// work runs in parallel (TBB) and writes only to that ring's slots.
//
// Thread safety: one extractor per thread (it owns scratch buffers).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "localizer/sensor_data.hpp"
#include "repair/ring_model.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct FeaturePoint {
  Eigen::Vector3f p_m = Eigen::Vector3f::Zero();  // lidar frame at the point's own time
  float time_offset_s = 0.0f;                     // since the sweep's stamp_s
  float curvature = 0.0f;                         // c_i / azimuth step (see header comment)
  std::uint16_t ring = 0;
};

struct LoamFeatures {
  std::vector<FeaturePoint> sharp;       // strongest edges, <= max_sharp_per_sector each sector
  std::vector<FeaturePoint> less_sharp;  // superset of sharp
  std::vector<FeaturePoint> flat;        // flattest points, <= max_flat_per_sector each sector
  std::vector<FeaturePoint> less_flat;   // all eligible planar points, voxel-downsampled

  void clear() {
    sharp.clear();
    less_sharp.clear();
    flat.clear();
    less_flat.clear();
  }
};

struct LoamFeatureConfig {
  int neighbours_per_side = 5;  // K: |S| = 2K
  int sectors_per_ring = 6;
  int max_sharp_per_sector = 2;
  int max_less_sharp_per_sector = 20;
  int max_flat_per_sector = 4;
  // c_i / azimuth step above which a point may be an edge, below which
  // planar. Range noise alone gives a flat surface a curvature of about
  // sqrt(4K^2 + 2K) sigma / (2K d step) (K neighbours a side, depth d);
  // both thresholds are raised to `noise_sigmas` times that where it is
  // larger, so near surfaces of a noisy sensor do not turn into edges and
  // noisy planes stay planar. sigma is the sensor's range noise (from its
  // description).
  double edge_curvature_threshold = 1.0;
  double plane_curvature_threshold = 0.5;
  double range_noise_m = 0.02;
  double noise_sigmas = 4.0;
  double min_range_m = 1.0;
  double max_range_m = 100.0;
  // Depth jump between ring neighbours, relative to the nearer depth, that
  // marks the far side as possibly occluded (criterion b).
  double occlusion_relative_depth_jump = 0.1;
  // Incidence beyond which a surface counts as parallel to the beam
  // (criterion a): neighbour spacing > depth * angle / cos(this).
  double max_incidence_deg = 80.0;
  // A window of 2K+1 points must span at most this many times 2K columns.
  double max_window_column_ratio = 1.5;
  double less_flat_voxel_m = 0.2;

  // kInvalidArgument naming the bad field.
  Status validate() const;
};

class LoamFeatureExtractor {
 public:
  // kInvalidArgument for a bad config or an empty ring model.
  static Result<LoamFeatureExtractor> create(RingModel ring_model, LoamFeatureConfig config);

  // Fills `out` (cleared first, capacity kept) with the features of `scan`.
  // Non-finite points and points outside the range limits are ignored.
  // kInvalidArgument when a point's ring id is outside the ring model (the
  // sensor description does not match the scan).
  Status extract(const LidarScan& scan, LoamFeatures& out);

  const RingModel& ring_model() const { return ring_model_; }
  const LoamFeatureConfig& config() const { return config_; }

 private:
  LoamFeatureExtractor(RingModel ring_model, LoamFeatureConfig config);

  void process_ring(const LidarScan& scan, int ring);
  void downsample_less_flat(LoamFeatures& out);

  RingModel ring_model_;
  LoamFeatureConfig config_;
  double incidence_factor_ = 1.0;  // 1 / cos(max incidence)

  // Usable points bucketed by ring: ring r owns slots [ring_begin_[r],
  // ring_begin_[r + 1]) of every per-slot array, sorted by azimuth.
  std::vector<std::int32_t> ring_begin_;
  std::vector<std::int32_t> ring_fill_;
  std::vector<float> point_azimuth_;  // per scan point, NaN when unusable
  std::vector<std::int32_t> order_;   // slot -> point index
  std::vector<float> depth_;
  std::vector<float> azimuth_;
  std::vector<float> curvature_;
  std::vector<std::uint8_t> eligible_;
  std::vector<std::int8_t> label_;  // 2 sharp, 1 less sharp, -1 flat, -2 less flat, 0 none
  std::vector<std::uint8_t> suppressed_;
  std::vector<std::int32_t> sort_buffer_;  // per slot, sectors sorted in place
  std::vector<std::pair<std::uint64_t, std::uint32_t>> voxel_keys_;
  std::vector<FeaturePoint> less_flat_raw_;
};

}  // namespace fleetmap
