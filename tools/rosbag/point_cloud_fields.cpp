#include "tools/rosbag/point_cloud_fields.hpp"

#include <cstring>

namespace fleetmap::rosbag {

namespace {

// A cloud larger than this is refused (an Ouster OS-128 sweep is 262 k points).
constexpr std::uint64_t kMaxCloudPoints = 8u << 20;

double read_value(const char* p, std::uint8_t datatype) {
  switch (static_cast<PointFieldType>(datatype)) {
    case PointFieldType::kInt8: return static_cast<std::int8_t>(*p);
    case PointFieldType::kUInt8: return static_cast<std::uint8_t>(*p);
    case PointFieldType::kInt16: {
      std::int16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    case PointFieldType::kUInt16: {
      std::uint16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    case PointFieldType::kInt32: {
      std::int32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case PointFieldType::kUInt32: {
      std::uint32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case PointFieldType::kFloat32: {
      float v;
      std::memcpy(&v, p, 4);
      return static_cast<double>(v);
    }
    case PointFieldType::kFloat64: {
      double v;
      std::memcpy(&v, p, 8);
      return v;
    }
  }
  return 0.0;
}

}  // namespace

Result<CloudLayout> cloud_layout(const PointCloud2& cloud) {
  if (cloud.is_bigendian) return InvalidArgument("PointCloud2: big-endian clouds are not supported");
  CloudLayout layout;
  for (const PointField& f : cloud.fields) {
    const int bytes = point_field_bytes(f.datatype);
    if (bytes == 0) continue;  // unknown datatype: a field the importer does not need
    if (static_cast<std::uint64_t>(f.offset) + static_cast<std::uint64_t>(bytes) > cloud.point_step) {
      return InvalidArgument("PointCloud2: field " + f.name + " at offset " + std::to_string(f.offset) +
                             " lies beyond point_step " + std::to_string(cloud.point_step));
    }
    const FieldRef ref{f.offset, f.datatype};
    if (f.name == "x")
      layout.x = ref;
    else if (f.name == "y")
      layout.y = ref;
    else if (f.name == "z")
      layout.z = ref;
    else if (f.name == "intensity" || (f.name == "reflectivity" && !layout.intensity.present()))
      layout.intensity = ref;
    else if (f.name == "ring" || f.name == "line" || f.name == "channel")
      layout.ring = ref;
    else if (f.name == "time" || f.name == "t" || f.name == "offset_time" || f.name == "timestamp") {
      layout.time = ref;
      layout.time_field = f.name;
      const bool is_float = f.datatype == static_cast<std::uint8_t>(PointFieldType::kFloat32) ||
                            f.datatype == static_cast<std::uint8_t>(PointFieldType::kFloat64);
      if (f.name == "timestamp")
        layout.time_kind = is_float ? PointTimeKind::kAbsoluteSeconds : PointTimeKind::kRelativeNs;
      else if (f.name == "time")
        layout.time_kind = is_float ? PointTimeKind::kRelativeSeconds : PointTimeKind::kRelativeNs;
      else
        layout.time_kind = PointTimeKind::kRelativeNs;
    }
  }
  if (!layout.x.present() || !layout.y.present() || !layout.z.present()) {
    return InvalidArgument("PointCloud2: no x, y, z fields");
  }
  const std::uint64_t points = static_cast<std::uint64_t>(cloud.width) * cloud.height;
  if (points > kMaxCloudPoints) {
    return ResourceExhausted("PointCloud2 of " + std::to_string(points) + " points exceeds the limit of " +
                             std::to_string(kMaxCloudPoints));
  }
  if (points > 0) {
    if (static_cast<std::uint64_t>(cloud.width) * cloud.point_step > cloud.row_step) {
      return InvalidArgument("PointCloud2: row_step " + std::to_string(cloud.row_step) + " < width x point_step");
    }
    if (static_cast<std::uint64_t>(cloud.row_step) * cloud.height > cloud.data.size()) {
      return InvalidArgument("PointCloud2: data holds " + std::to_string(cloud.data.size()) + " bytes, rows need " +
                             std::to_string(static_cast<std::uint64_t>(cloud.row_step) * cloud.height));
    }
  }
  return layout;
}

void for_each_point(const PointCloud2& cloud, const CloudLayout& layout,
                    const std::function<void(const CloudPoint&)>& fn) {
  const double stamp_s = static_cast<double>(cloud.header.stamp_ns) * 1e-9;
  CloudPoint p;
  for (std::uint32_t row = 0; row < cloud.height; ++row) {
    const char* base = cloud.data.data() + static_cast<std::size_t>(row) * cloud.row_step;
    for (std::uint32_t col = 0; col < cloud.width; ++col) {
      const char* q = base + static_cast<std::size_t>(col) * cloud.point_step;
      p.x = read_value(q + layout.x.offset, layout.x.datatype);
      p.y = read_value(q + layout.y.offset, layout.y.datatype);
      p.z = read_value(q + layout.z.offset, layout.z.datatype);
      p.intensity =
          layout.intensity.present() ? read_value(q + layout.intensity.offset, layout.intensity.datatype) : 0.0;
      p.ring = layout.ring.present() ? static_cast<int>(read_value(q + layout.ring.offset, layout.ring.datatype)) : -1;
      p.time_s = 0.0;
      if (layout.time.present()) {
        const double t = read_value(q + layout.time.offset, layout.time.datatype);
        switch (layout.time_kind) {
          case PointTimeKind::kRelativeSeconds: p.time_s = t; break;
          case PointTimeKind::kRelativeNs: p.time_s = t * 1e-9; break;
          case PointTimeKind::kAbsoluteSeconds: p.time_s = t - stamp_s; break;
          case PointTimeKind::kNone: break;
        }
      }
      fn(p);
    }
  }
}

}  // namespace fleetmap::rosbag
