// NdtMatcher's cost: the NDT score of a source cloud over the target and its
// gradient and Hessian (Magnusson 2009, eq. 6.9-6.13), summed in parallel;
// the optimisation that uses it is in ndt_matcher.cpp.
#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>

#include "localizer/fast_exp.hpp"
#include "localizer/ndt_matcher.hpp"
#include "localizer/ndt_voxel_memo.hpp"

namespace fleetmap {
namespace {

// Neighbour offsets ordered so that the first 1, 7 or 27 are the voxel
// itself, then its 6 face neighbours, then the 20 edge/corner neighbours.
constexpr std::array<std::array<int, 3>, 27> make_neighbour_offsets() {
  std::array<std::array<int, 3>, 27> offsets{};
  offsets[0] = {0, 0, 0};
  offsets[1] = {1, 0, 0};
  offsets[2] = {-1, 0, 0};
  offsets[3] = {0, 1, 0};
  offsets[4] = {0, -1, 0};
  offsets[5] = {0, 0, 1};
  offsets[6] = {0, 0, -1};
  int n = 7;
  for (int dx = -1; dx <= 1; ++dx) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dz = -1; dz <= 1; ++dz) {
        const int nonzero = (dx != 0) + (dy != 0) + (dz != 0);
        if (nonzero >= 2) offsets[static_cast<std::size_t>(n++)] = {dx, dy, dz};
      }
    }
  }
  return offsets;
}
constexpr auto kNeighbourOffsets = make_neighbour_offsets();

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

// Per-thread partial sums of the cost and its derivatives (fixed size: no
// allocation when TBB copies or joins them).
struct Accumulator {
  double cost = 0.0;
  Vector6d gradient = Vector6d::Zero();
  Matrix6d hessian = Matrix6d::Zero();
  std::size_t num_points = 0;
  std::size_t num_inliers = 0;

  void join(const Accumulator& other) {
    cost += other.cost;
    gradient += other.gradient;
    hessian += other.hessian;
    num_points += other.num_points;
    num_inliers += other.num_inliers;
  }
};

// Gradient (eq. 6.12) and Hessian (eq. 6.13) terms of one source point
// from the sums over its cells of s*a (sum_sa) and of s*(C - d2 a a^T)
// (sum_p), with r the point rotated into the target axes.
void add_point_derivatives(const Eigen::Vector3d& r, const Eigen::Vector3d& sum_sa, const Eigen::Matrix3d& sum_p,
                           Accumulator& acc) {
  // Gradient: s * q^T C^-1 dx/dp, with dx/dv = I, dx/dw = -[r]x.
  acc.gradient.head<3>() += sum_sa;
  acc.gradient.tail<3>() += r.cross(sum_sa);
  // Hessian: s * (-d2 g g^T + J^T C^-1 J + q^T C^-1 d2x/dp2), g = J^T a,
  // J = [I, -X], summed over the cells: with P = sum_p,
  // [P, -P X; X P, -X P X] plus the second-derivative term in sum_sa.
  const Eigen::Matrix3d X = skew(r);
  const Eigen::Matrix3d PX = sum_p * X;
  acc.hessian.topLeftCorner<3, 3>() += sum_p;
  acc.hessian.topRightCorner<3, 3>() -= PX;
  acc.hessian.bottomLeftCorner<3, 3>() -= PX.transpose();
  acc.hessian.bottomRightCorner<3, 3>() +=
      -X * PX + 0.5 * (r * sum_sa.transpose() + sum_sa * r.transpose()) - r.dot(sum_sa) * Eigen::Matrix3d::Identity();
}

// add_point_derivatives for the float kernel, with P given by its upper
// triangle (xx, xy, xz, yy, yz, zz): the same terms written out, and only
// the Hessian's upper triangle (the caller mirrors it once per evaluation).
void add_point_derivatives_upper(const Eigen::Vector3d& r, const Eigen::Vector3d& sa, const double* p,
                                 Accumulator& acc) {
  const double x = r.x(), y = r.y(), z = r.z();
  acc.gradient.head<3>() += sa;
  acc.gradient.tail<3>() += r.cross(sa);
  const double P[3][3] = {{p[0], p[1], p[2]}, {p[1], p[3], p[4]}, {p[2], p[4], p[5]}};
  // PX = P [r]x, row by row.
  double PX[3][3];
  for (int i = 0; i < 3; ++i) {
    PX[i][0] = P[i][1] * z - P[i][2] * y;
    PX[i][1] = P[i][2] * x - P[i][0] * z;
    PX[i][2] = P[i][0] * y - P[i][1] * x;
  }
  Matrix6d& H = acc.hessian;
  for (int i = 0; i < 3; ++i) {
    for (int j = i; j < 3; ++j) H(i, j) += P[i][j];
    for (int j = 0; j < 3; ++j) H(i, 3 + j) -= PX[i][j];
  }
  // -[r]x PX (upper triangle), plus sym(r sa^T) - (r . sa) I.
  const double r_sa = r.dot(sa);
  const double XPX[3][3] = {{-z * PX[1][0] + y * PX[2][0], -z * PX[1][1] + y * PX[2][1], -z * PX[1][2] + y * PX[2][2]},
                            {0.0, z * PX[0][1] - x * PX[2][1], z * PX[0][2] - x * PX[2][2]},
                            {0.0, 0.0, -y * PX[0][2] + x * PX[1][2]}};
  for (int i = 0; i < 3; ++i) {
    for (int j = i; j < 3; ++j) {
      H(3 + i, 3 + j) += -XPX[i][j] + 0.5 * (r(i) * sa(j) + sa(i) * r(j)) - (i == j ? r_sa : 0.0);
    }
  }
}

// The (point, cell) pairs of a run of consecutive source points, as
// structure of arrays so score_pairs' loops vectorise. A point's pairs are
// contiguous; points without a cell are not stored.
struct PairBatch {
  static constexpr std::size_t kCapacity = 256;  // pairs (>= 27, the largest neighbourhood)
  // Inputs: point minus cell mean, and the cell's inverse covariance
  // (upper triangle xx, xy, xz, yy, yz, zz).
  float qx[kCapacity], qy[kCapacity], qz[kCapacity];
  float c[6][kCapacity];
  // Outputs: the exponent, e = exp(exponent), a = C^-1 q (then s * a) and
  // s * (C^-1 - d2 a a^T) (upper triangle).
  float exponent[kCapacity], e[kCapacity];
  float a[3][kCapacity];
  float p[6][kCapacity];
  std::size_t pairs = 0;
  // Per stored point: its rotated position r and one past its last pair.
  Eigen::Vector3d r[kCapacity];
  std::uint16_t pairs_end[kCapacity];
  std::size_t points = 0;

  void add_pair(const Eigen::Vector3d& x, const NdtTarget::PackedCell& cell) {
    // The difference in double, then float: exact to float however far
    // the point is from the target frame's origin.
    qx[pairs] = static_cast<float>(x.x() - cell.mean_m[0]);
    qy[pairs] = static_cast<float>(x.y() - cell.mean_m[1]);
    qz[pairs] = static_cast<float>(x.z() - cell.mean_m[2]);
    for (int k = 0; k < 6; ++k) c[k][pairs] = cell.inverse_covariance[k];
    ++pairs;
  }
  void end_point(const Eigen::Vector3d& rotated) {
    r[points] = rotated;
    pairs_end[points] = static_cast<std::uint16_t>(pairs);
    ++points;
  }
};

struct PairConstants {
  float half_d2;  // d2 / 2
  float d2;
  float s_scale;  // -d1 * d2 (> 0): s = s_scale * e
};

// Below this exponent double's exp underflows to 0: the double kernel's
// test for a pair that counts (a point with such a pair is an inlier).
constexpr float kDoubleExpUnderflow = -745.0f;

// Magnusson eq. 6.9-6.13 per pair, in float: the exponent -d2/2 q^T C^-1 q,
// its exp, and (with derivatives) s * a and s * (C^-1 - d2 a a^T).
void score_pairs(PairBatch& b, const PairConstants& k, bool with_derivatives) {
  const std::size_t n = b.pairs;
  for (std::size_t i = 0; i < n; ++i) {
    const float qx = b.qx[i], qy = b.qy[i], qz = b.qz[i];
    const float ax = b.c[0][i] * qx + b.c[1][i] * qy + b.c[2][i] * qz;
    const float ay = b.c[1][i] * qx + b.c[3][i] * qy + b.c[4][i] * qz;
    const float az = b.c[2][i] * qx + b.c[4][i] * qy + b.c[5][i] * qz;
    const float m2 = qx * ax + qy * ay + qz * az;
    // C^-1 is positive definite: a negative m2 is rounding at q ~ 0.
    b.exponent[i] = -k.half_d2 * (m2 < 0.0f ? 0.0f : m2);
    b.a[0][i] = ax;
    b.a[1][i] = ay;
    b.a[2][i] = az;
  }
  fast_exp(b.exponent, b.e, n);
  if (!with_derivatives) return;
  for (std::size_t i = 0; i < n; ++i) {
    const float s = k.s_scale * b.e[i];
    const float ax = b.a[0][i], ay = b.a[1][i], az = b.a[2][i];
    const float sd2 = s * k.d2;
    b.p[0][i] = s * b.c[0][i] - sd2 * ax * ax;
    b.p[1][i] = s * b.c[1][i] - sd2 * ax * ay;
    b.p[2][i] = s * b.c[2][i] - sd2 * ax * az;
    b.p[3][i] = s * b.c[3][i] - sd2 * ay * ay;
    b.p[4][i] = s * b.c[4][i] - sd2 * ay * az;
    b.p[5][i] = s * b.c[5][i] - sd2 * az * az;
    b.a[0][i] = s * ax;
    b.a[1][i] = s * ay;
    b.a[2][i] = s * az;
  }
}

// Scores the batch's pairs and adds each point's cost, gradient and Hessian
// terms (summed in double) to acc; empties the batch.
void add_batch(PairBatch& b, const PairConstants& k, double d1, bool with_derivatives, Accumulator& acc) {
  score_pairs(b, k, with_derivatives);
  // The running cost in a register (the same additions in the same order as
  // into acc.cost): through memory every pair waited for the previous store.
  double cost = acc.cost;
  std::size_t i = 0;
  for (std::size_t point = 0; point < b.points; ++point) {
    bool found = false;
    Eigen::Vector3d sum_sa = Eigen::Vector3d::Zero();
    double sum_p[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    for (; i < b.pairs_end[point]; ++i) {
      if (!(b.exponent[i] >= kDoubleExpUnderflow)) continue;
      found = true;
      cost += d1 * static_cast<double>(b.e[i]);
      if (!with_derivatives) continue;
      sum_sa += Eigen::Vector3d(b.a[0][i], b.a[1][i], b.a[2][i]);
      for (int j = 0; j < 6; ++j) sum_p[j] += static_cast<double>(b.p[j][i]);
    }
    if (found) ++acc.num_inliers;
    if (!with_derivatives || !found) continue;
    add_point_derivatives_upper(b.r[point], sum_sa, sum_p, acc);
  }
  acc.cost = cost;
  b.pairs = 0;
  b.points = 0;
}

bool finite_point(const Eigen::Vector3f& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z());
}

}  // namespace

NdtEvaluation NdtMatcher::evaluate(const NdtTarget& target, const std::vector<Eigen::Vector3f>& source_points,
                                   const Eigen::Isometry3d& T_target_source, bool with_derivatives) {
  return evaluate_with(target, source_points, T_target_source, with_derivatives, settings_.neighbours, nullptr);
}

NdtEvaluation NdtMatcher::evaluate_with(const NdtTarget& target, const std::vector<Eigen::Vector3f>& source_points,
                                        const Eigen::Isometry3d& T_target_source, bool with_derivatives,
                                        NdtNeighbours neighbours, CellCache* cache) {
  const NdtGaussFit fit = ndt_gauss_fit(settings_.outlier_ratio, target.resolution_m());
  const double d1 = fit.d1;
  const double d2 = fit.d2;
  const std::size_t num_neighbours = static_cast<std::size_t>(neighbours);
  const Eigen::Matrix3d R = T_target_source.linear();
  const Eigen::Vector3d t = T_target_source.translation();
  const std::vector<NdtTarget::Cell>& cells = target.cells();
  if (cache) {
    assert(cache->target == &target && cache->num_neighbours == num_neighbours &&
           cache->keys.size() == source_points.size());
  }

  // The cells around a point's voxel: the same voxel gives the same cells,
  // so a point that stays in its voxel between evaluations of one match
  // (most do, the steps are small) skips its hash lookups.
  auto cells_around = [&](std::size_t i, const VoxelKey& key, VoxelMemo& memo,
                          std::uint32_t* local_cells) -> const std::uint32_t* {
    const std::uint64_t packed = key.packed();
    if (cache && cache->keys[i] == packed) return &cache->cells[i * num_neighbours];
    std::uint32_t* out = cache ? &cache->cells[i * num_neighbours] : local_cells;
    for (std::size_t n = 0; n < num_neighbours; ++n) {
      const auto& o = kNeighbourOffsets[n];
      out[n] = memo.cell_index(target, VoxelKey{key.ix + o[0], key.iy + o[1], key.iz + o[2]});
    }
    if (cache) cache->keys[i] = packed;
    return out;
  };

  auto double_body = [&](const tbb::blocked_range<std::size_t>& range, Accumulator acc) {
    std::uint32_t local_cells[27];
    VoxelMemo memo;
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      const Eigen::Vector3f& p_source = source_points[i];
      if (!finite_point(p_source)) continue;
      ++acc.num_points;
      const Eigen::Vector3d r = R * p_source.cast<double>();  // rotated, relative to the sensor
      const Eigen::Vector3d x = r + t;                        // target frame
      const auto key = target.key_of(x);
      if (!key) continue;
      const std::uint32_t* cell_indices = cells_around(i, *key, memo, local_cells);
      // Sums over this point's cells of s*a, s*C and s*a*a^T: the gradient
      // and Hessian of eq. 6.12-6.13 are linear in them once the point's
      // Jacobian [I; -[r]x] is factored out, so the 6x6 terms are built once
      // per point instead of once per (point, cell) pair.
      bool found = false;
      Eigen::Vector3d sum_sa = Eigen::Vector3d::Zero();
      Eigen::Matrix3d sum_p = Eigen::Matrix3d::Zero();  // sum of s * (C - d2 a a^T)
      for (std::size_t n = 0; n < num_neighbours; ++n) {
        if (cell_indices[n] == NdtTarget::kNoCell) continue;
        const NdtTarget::Cell& cell = cells[cell_indices[n]];
        const Eigen::Vector3d q = x - cell.mean_m;
        const Eigen::Vector3d a = cell.inverse_covariance * q;
        const double mahalanobis2 = q.dot(a);
        const double e = std::exp(-0.5 * d2 * mahalanobis2);  // Magnusson eq. 6.9
        if (!(e > 0.0 && e <= 1.0)) continue;                 // underflow or NaN: no contribution
        found = true;
        acc.cost += d1 * e;
        if (!with_derivatives) continue;
        const double s = -d1 * d2 * e;  // > 0
        sum_sa.noalias() += s * a;
        sum_p.noalias() += s * (cell.inverse_covariance - d2 * a * a.transpose());
      }
      if (found) ++acc.num_inliers;
      if (!with_derivatives || !found) continue;
      add_point_derivatives(r, sum_sa, sum_p, acc);
    }
    return acc;
  };

  // The same sums with the per-pair terms in float over batches of pairs
  // (PairBatch, score_pairs); transforms, voxel keys, the point-to-mean
  // differences and all sums stay in double.
  const std::vector<NdtTarget::PackedCell>& packed_cells = target.packed_cells();
  const PairConstants constants{static_cast<float>(0.5 * d2), static_cast<float>(d2), static_cast<float>(-d1 * d2)};
  auto float_body = [&](const tbb::blocked_range<std::size_t>& range, Accumulator acc) {
    std::uint32_t local_cells[27];
    VoxelMemo memo;
    PairBatch batch;
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      const Eigen::Vector3f& p_source = source_points[i];
      if (!finite_point(p_source)) continue;
      ++acc.num_points;
      const Eigen::Vector3d r = R * p_source.cast<double>();
      const Eigen::Vector3d x = r + t;
      const auto key = target.key_of(x);
      if (!key) continue;
      const std::uint32_t* cell_indices = cells_around(i, *key, memo, local_cells);
      if (batch.pairs + num_neighbours > PairBatch::kCapacity) {
        add_batch(batch, constants, d1, with_derivatives, acc);
      }
      const std::size_t first = batch.pairs;
      for (std::size_t n = 0; n < num_neighbours; ++n) {
        if (cell_indices[n] == NdtTarget::kNoCell) continue;
        batch.add_pair(x, packed_cells[cell_indices[n]]);
      }
      if (batch.pairs != first) batch.end_point(r);
    }
    add_batch(batch, constants, d1, with_derivatives, acc);
    return acc;
  };

  Accumulator total;
  arena_.execute([&] {
    const tbb::blocked_range<std::size_t> all(0, source_points.size(), 256);
    auto join = [](Accumulator a, const Accumulator& b) {
      a.join(b);
      return a;
    };
    total = settings_.float_kernel ? tbb::parallel_reduce(all, Accumulator{}, float_body, join)
                                   : tbb::parallel_reduce(all, Accumulator{}, double_body, join);
  });
  NdtEvaluation out;
  out.cost = total.cost;
  out.gradient = total.gradient;
  out.hessian = total.hessian;
  if (settings_.float_kernel) out.hessian.triangularView<Eigen::StrictlyLower>() = out.hessian.transpose();
  out.num_points = total.num_points;
  out.num_inliers = total.num_inliers;
  return out;
}

void NdtMatcher::CellCache::reset(const NdtTarget& t, std::size_t points, std::size_t neighbours) {
  target = &t;
  num_neighbours = neighbours;
  keys.assign(points, VoxelKey::kEmptyKey);
  cells.resize(points * neighbours);
}

}  // namespace fleetmap
