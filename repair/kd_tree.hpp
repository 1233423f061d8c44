// A small static 3-D kd-tree for nearest-neighbour correspondences (the
// scan-to-scan step of LOAM searches the previous sweep's features).
//
// Built by median splits on the widest axis into leaves of <= kLeafSize
// points (Friedman, Bentley & Finkel 1977). Building reuses the tree's
// buffers, so rebuilding every scan does not allocate after warm-up; queries
// never allocate (k-NN results go to caller-provided fixed arrays) and are
// const, so many threads may query one tree at once.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace fleetmap {

class KdTree3f {
 public:
  static constexpr int kLeafSize = 8;
  static constexpr int kMaxK = 16;

  // Indexes `points` (copied); indices returned by queries refer to it.
  void build(const std::vector<Eigen::Vector3f>& points);

  std::size_t size() const { return points_.size(); }
  const Eigen::Vector3f& point(std::uint32_t i) const { return points_[i]; }

  // The nearest point to q within sqrt(max_dist2) that `accept(index)`
  // admits; false when there is none.
  template <typename Accept>
  bool nearest(const Eigen::Vector3f& q, float max_dist2, Accept&& accept, std::uint32_t& index,
               float& dist2) const {
    if (nodes_.empty()) return false;
    index = 0;
    dist2 = max_dist2;
    bool found = false;
    nearest_impl(0, q, accept, index, dist2, found);
    return found;
  }

  // Up to k (<= kMaxK) nearest points within sqrt(max_dist2), sorted by
  // distance, into indices/dist2 (arrays of at least k). Returns the count.
  int knn(const Eigen::Vector3f& q, int k, float max_dist2, std::uint32_t* indices, float* dist2) const;

 private:
  struct Node {
    std::uint32_t begin = 0, end = 0;  // range in order_ (leaves)
    std::int32_t left = -1, right = -1;
    float split = 0.0f;
    std::int8_t axis = -1;  // -1 = leaf
  };
  std::int32_t build_impl(std::uint32_t begin, std::uint32_t end);
  void knn_impl(std::int32_t node, const Eigen::Vector3f& q, int k, int& count, std::uint32_t* indices,
                float* dist2, float& worst) const;

  template <typename Accept>
  void nearest_impl(std::int32_t id, const Eigen::Vector3f& q, Accept& accept, std::uint32_t& index, float& best,
                    bool& found) const {
    const Node& n = nodes_[static_cast<std::size_t>(id)];
    if (n.axis < 0) {
      for (std::uint32_t i = n.begin; i < n.end; ++i) {
        const std::uint32_t idx = order_[i];
        const float d2 = (points_[idx] - q).squaredNorm();
        if (d2 < best && accept(idx)) {
          best = d2;
          index = idx;
          found = true;
        }
      }
      return;
    }
    const float diff = q[n.axis] - n.split;
    const std::int32_t near = diff < 0.0f ? n.left : n.right;
    const std::int32_t far = diff < 0.0f ? n.right : n.left;
    nearest_impl(near, q, accept, index, best, found);
    if (diff * diff < best) nearest_impl(far, q, accept, index, best, found);
  }

  std::vector<Eigen::Vector3f> points_;
  std::vector<std::uint32_t> order_;
  std::vector<Node> nodes_;
};

}  // namespace fleetmap
