#include "repair/kd_tree.hpp"

#include <algorithm>
#include <cassert>

namespace fleetmap {

void KdTree3f::build(const std::vector<Eigen::Vector3f>& points) {
  points_.assign(points.begin(), points.end());
  order_.resize(points_.size());
  for (std::uint32_t i = 0; i < order_.size(); ++i) order_[i] = i;
  nodes_.clear();
  if (!points_.empty()) build_impl(0, static_cast<std::uint32_t>(points_.size()));
}

std::int32_t KdTree3f::build_impl(std::uint32_t begin, std::uint32_t end) {
  const auto id = static_cast<std::int32_t>(nodes_.size());
  nodes_.emplace_back();
  if (end - begin <= static_cast<std::uint32_t>(kLeafSize)) {
    nodes_.back().begin = begin;
    nodes_.back().end = end;
    return id;
  }
  Eigen::Vector3f lo = points_[order_[begin]], hi = lo;
  for (std::uint32_t i = begin + 1; i < end; ++i) {
    lo = lo.cwiseMin(points_[order_[i]]);
    hi = hi.cwiseMax(points_[order_[i]]);
  }
  int axis = 0;
  (hi - lo).maxCoeff(&axis);
  const std::uint32_t mid = begin + (end - begin) / 2;
  std::nth_element(order_.begin() + begin, order_.begin() + mid, order_.begin() + end,
                   [&](std::uint32_t a, std::uint32_t b) { return points_[a][axis] < points_[b][axis]; });
  const float split = points_[order_[mid]][axis];
  const std::int32_t left = build_impl(begin, mid);
  const std::int32_t right = build_impl(mid, end);
  Node& n = nodes_[static_cast<std::size_t>(id)];
  n.axis = static_cast<std::int8_t>(axis);
  n.split = split;
  n.left = left;
  n.right = right;
  return id;
}

int KdTree3f::knn(const Eigen::Vector3f& q, int k, float max_dist2, std::uint32_t* indices, float* dist2) const {
  assert(k >= 1 && k <= kMaxK);
  if (nodes_.empty()) return 0;
  int count = 0;
  float worst = max_dist2;
  knn_impl(0, q, k, count, indices, dist2, worst);
  return count;
}

void KdTree3f::knn_impl(std::int32_t id, const Eigen::Vector3f& q, int k, int& count, std::uint32_t* indices,
                        float* dist2, float& worst) const {
  const Node& n = nodes_[static_cast<std::size_t>(id)];
  if (n.axis < 0) {
    for (std::uint32_t i = n.begin; i < n.end; ++i) {
      const std::uint32_t idx = order_[i];
      const float d2 = (points_[idx] - q).squaredNorm();
      if (d2 >= worst && count == k) continue;
      if (count < k && d2 >= worst) continue;  // outside the radius
      // Insertion into the sorted result list.
      int pos = count < k ? count++ : k - 1;
      while (pos > 0 && dist2[pos - 1] > d2) {
        dist2[pos] = dist2[pos - 1];
        indices[pos] = indices[pos - 1];
        --pos;
      }
      dist2[pos] = d2;
      indices[pos] = idx;
      if (count == k) worst = dist2[k - 1];
    }
    return;
  }
  const float diff = q[n.axis] - n.split;
  const std::int32_t near = diff < 0.0f ? n.left : n.right;
  const std::int32_t far = diff < 0.0f ? n.right : n.left;
  knn_impl(near, q, k, count, indices, dist2, worst);
  if (diff * diff < worst) knn_impl(far, q, k, count, indices, dist2, worst);
}

}  // namespace fleetmap
