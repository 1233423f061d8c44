#include "mapserver/ply_reader.hpp"

#include <pcl/PCLPointCloud2.h>
#include <pcl/io/ply_io.h>
#include <sys/stat.h>

#include <cstring>
#include <optional>

#include "mapserver/ply_header.hpp"

namespace fleetmap {

namespace {

struct FieldRef {
  std::size_t offset = 0;
  std::uint8_t datatype = 0;
};

double decode(const std::uint8_t* p, std::uint8_t datatype) {
  switch (datatype) {
    case pcl::PCLPointField::INT8: { std::int8_t v; std::memcpy(&v, p, 1); return v; }
    case pcl::PCLPointField::UINT8: return p[0];
    case pcl::PCLPointField::INT16: { std::int16_t v; std::memcpy(&v, p, 2); return v; }
    case pcl::PCLPointField::UINT16: { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
    case pcl::PCLPointField::INT32: { std::int32_t v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::UINT32: { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::FLOAT64: { double v; std::memcpy(&v, p, 8); return v; }
    default: { float v; std::memcpy(&v, p, 4); return static_cast<double>(v); }
  }
}

// The loaded cloud, handed out in chunks like any other PointStream.
class PlyPointStream final : public PointStream {
 public:
  PlyPointStream(PointStreamInfo info, pcl::PCLPointCloud2 cloud, FieldRef x, FieldRef y, FieldRef z,
                 std::optional<FieldRef> intensity)
      : info_(std::move(info)), cloud_(std::move(cloud)), x_(x), y_(y), z_(z), intensity_(intensity) {}

  const PointStreamInfo& info() const override { return info_; }
  std::uint64_t bytes_consumed() const override { return info_.file_bytes; }

  Result<std::size_t> read(SourcePoint* out, std::size_t capacity) override {
    const std::size_t n = std::min<std::uint64_t>(capacity, info_.declared_points - next_);
    for (std::size_t k = 0; k < n; ++k) {
      const std::uint8_t* p = cloud_.data.data() + (next_ + k) * cloud_.point_step;
      out[k].x = decode(p + x_.offset, x_.datatype);
      out[k].y = decode(p + y_.offset, y_.datatype);
      out[k].z = decode(p + z_.offset, z_.datatype);
      out[k].intensity = intensity_ ? static_cast<float>(decode(p + intensity_->offset, intensity_->datatype)) : 0.0f;
    }
    next_ += n;
    return n;
  }

 private:
  PointStreamInfo info_;
  pcl::PCLPointCloud2 cloud_;
  FieldRef x_, y_, z_;
  std::optional<FieldRef> intensity_;
  std::uint64_t next_ = 0;
};

}  // namespace

Result<std::unique_ptr<PointStream>> open_ply_point_stream(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) return NotFound("cannot open '" + path + "'");
  // PCL allocates for the counts the header declares: check them against the
  // file's size first.
  FLEETMAP_RETURN_IF_ERROR(read_ply_file_header(path).status());
  pcl::PCLPointCloud2 cloud;
  pcl::PLYReader reader;
  Eigen::Vector4f origin;
  Eigen::Quaternionf orientation;
  int version = 0;
  if (reader.read(path, cloud, origin, orientation, version, 0) < 0) {
    return InvalidArgument(path + ": not a readable PLY file (PCL's PLY reader refused it)");
  }
  auto find = [&](const char* name) -> std::optional<FieldRef> {
    for (const pcl::PCLPointField& f : cloud.fields) {
      if (f.name == name) return FieldRef{f.offset, f.datatype};
    }
    return std::nullopt;
  };
  const auto x = find("x"), y = find("y"), z = find("z");
  if (!x || !y || !z) return InvalidArgument(path + ": PLY vertices need x, y and z properties");
  const std::uint64_t points = static_cast<std::uint64_t>(cloud.width) * cloud.height;
  if (cloud.data.size() < points * cloud.point_step) {
    return DataLoss(path + ": PLY holds fewer vertex bytes than it declares");
  }
  PointStreamInfo info;
  info.path = path;
  info.format = "ply";
  info.declared_points = points;
  info.has_intensity = find("intensity").has_value();
  info.double_xyz = x->datatype == pcl::PCLPointField::FLOAT64;
  info.file_bytes = static_cast<std::uint64_t>(st.st_size);
  return std::unique_ptr<PointStream>(new PlyPointStream(std::move(info), std::move(cloud), *x, *y, *z,
                                                         find("intensity")));
}

}  // namespace fleetmap
