#include "tools/dataset/pcd_io.hpp"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "tools/dataset/internal/le_bytes.hpp"

namespace fleetmap::dataset {

namespace {

using namespace internal;

std::string make_header(const std::vector<PcdField>& fields, std::uint64_t points, const char* data) {
  std::ostringstream h;
  h << "# .PCD v0.7 - Point Cloud Data file format (written by fleetmap)\nVERSION 0.7\nFIELDS";
  for (const auto& f : fields) h << ' ' << f.name;
  h << "\nSIZE";
  for (const auto& f : fields) h << ' ' << f.size;
  h << "\nTYPE";
  for (const auto& f : fields) h << ' ' << f.type;
  h << "\nCOUNT";
  for (std::size_t i = 0; i < fields.size(); ++i) h << " 1";
  h << "\nWIDTH " << points << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << points << "\nDATA " << data << "\n";
  return h.str();
}

Status write_file(const std::string& path, const std::string& header, const std::string& body) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return Unavailable("cannot create " + path + ": " + std::strerror(errno));
  out.write(header.data(), static_cast<std::streamsize>(header.size()));
  out.write(body.data(), static_cast<std::streamsize>(body.size()));
  out.close();
  if (!out) return Unavailable("cannot write " + path);
  return Status::Ok();
}

double read_binary_value(const char* p, const PcdField& f) {
  if (f.type == 'F' && f.size == 4) return get_f32(p);
  if (f.type == 'F' && f.size == 8) return get_f64(p);
  const std::uint64_t raw = get_le(p, f.size);
  if (f.type == 'U') return static_cast<double>(raw);
  // Sign-extend I1/I2/I4/I8.
  const int shift = 64 - 8 * f.size;
  return static_cast<double>(static_cast<std::int64_t>(raw << shift) >> shift);
}

}  // namespace

int PcdHeader::field_index(const std::string& name) const {
  for (std::size_t i = 0; i < fields.size(); ++i) {
    if (fields[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

std::size_t PcdHeader::point_bytes() const {
  std::size_t n = 0;
  for (const auto& f : fields) n += static_cast<std::size_t>(f.size);
  return n;
}

Result<PcdHeader> read_pcd_header(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound("cannot open " + path);
  in.seekg(0, std::ios::end);
  PcdHeader h;
  h.file_bytes = static_cast<std::uint64_t>(in.tellg());
  in.seekg(0);
  std::string line;
  std::vector<std::string> names, types;
  std::vector<int> sizes;
  int line_no = 0;
  bool have_points = false;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string key;
    fields >> key;
    const std::string where = path + ":" + std::to_string(line_no) + ": ";
    if (key == "FIELDS") {
      for (std::string v; fields >> v;) names.push_back(v);
    } else if (key == "SIZE") {
      for (int v; fields >> v;) sizes.push_back(v);
    } else if (key == "TYPE") {
      for (std::string v; fields >> v;) types.push_back(v);
    } else if (key == "COUNT") {
      for (int v; fields >> v;) {
        if (v != 1) return InvalidArgument(where + "fields with COUNT > 1 are not supported");
      }
    } else if (key == "POINTS") {
      long long n = -1;
      if (!(fields >> n) || n < 0) return InvalidArgument(where + "bad POINTS");
      h.points = static_cast<std::uint64_t>(n);
      have_points = true;
    } else if (key == "DATA") {
      fields >> h.data;
      h.data_offset = static_cast<std::uint64_t>(in.tellg());
      break;
    }
  }
  if (h.data.empty()) return InvalidArgument(path + ": no DATA line in the PCD header");
  if (!have_points) return InvalidArgument(path + ": no POINTS line in the PCD header");
  if (names.empty() || names.size() != sizes.size() || names.size() != types.size()) {
    return InvalidArgument(path + ": FIELDS, SIZE and TYPE lines disagree");
  }
  for (std::size_t i = 0; i < names.size(); ++i) {
    const char t = types[i].empty() ? '?' : types[i][0];
    const int s = sizes[i];
    const bool valid = (t == 'F' && (s == 4 || s == 8)) || ((t == 'U' || t == 'I') && (s == 1 || s == 2 || s == 4 || s == 8));
    if (!valid) return InvalidArgument(path + ": field " + names[i] + " has unsupported TYPE/SIZE");
    h.fields.push_back({names[i], t, s});
  }
  if (h.data == "binary") {
    const std::uint64_t expected = h.data_offset + h.points * h.point_bytes();
    if (h.file_bytes < expected) {
      return DataLoss(path + ": truncated: " + std::to_string(h.points) + " points need " + std::to_string(expected) +
                      " bytes, the file has " + std::to_string(h.file_bytes));
    }
  } else if (h.data != "ascii" && h.data != "binary_compressed") {
    return InvalidArgument(path + ": unknown DATA '" + h.data + "'");
  }
  return h;
}

void PcdCloudWriter::add(const CloudPoint& p) {
  put_f32(body_, p.x_m);
  put_f32(body_, p.y_m);
  put_f32(body_, p.z_m);
  put_f32(body_, p.intensity);
  ++points_;
}

Status PcdCloudWriter::finish() {
  const std::vector<PcdField> fields = {{"x", 'F', 4}, {"y", 'F', 4}, {"z", 'F', 4}, {"intensity", 'F', 4}};
  Status s = write_file(path_, make_header(fields, points_, "binary"), body_);
  body_.clear();
  body_.shrink_to_fit();
  return s;
}

Status write_scan_pcd(const std::string& path, const LidarScan& scan) {
  const std::vector<PcdField> fields = {{"x", 'F', 4},         {"y", 'F', 4},    {"z", 'F', 4},
                                        {"intensity", 'F', 4}, {"ring", 'U', 2}, {"time", 'F', 4}};
  std::string body;
  body.reserve(scan.points.size() * 22);
  for (const LidarPoint& p : scan.points) {
    put_f32(body, p.x_m);
    put_f32(body, p.y_m);
    put_f32(body, p.z_m);
    put_f32(body, p.intensity);
    put_u16(body, p.ring);
    put_f32(body, p.time_offset_s);
  }
  return write_file(path, make_header(fields, scan.points.size(), "binary"), body);
}

Result<std::vector<CloudPoint>> read_pcd_cloud(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(const PcdHeader h, read_pcd_header(path));
  if (h.data == "binary_compressed") {
    return Unimplemented(path + ": DATA binary_compressed is not read here (use `fleetmap import`)");
  }
  const int ix = h.field_index("x"), iy = h.field_index("y"), iz = h.field_index("z");
  const int ii = h.field_index("intensity");
  if (ix < 0 || iy < 0 || iz < 0) return InvalidArgument(path + ": needs x, y and z fields");
  std::vector<CloudPoint> out;
  out.reserve(h.points);
  std::ifstream in(path, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(h.data_offset));
  const std::size_t nf = h.fields.size();
  std::vector<double> v(nf);
  if (h.data == "binary") {
    std::vector<std::size_t> offsets(nf, 0);
    for (std::size_t i = 1; i < nf; ++i) offsets[i] = offsets[i - 1] + static_cast<std::size_t>(h.fields[i - 1].size);
    std::string row(h.point_bytes(), '\0');
    for (std::uint64_t n = 0; n < h.points; ++n) {
      if (!in.read(row.data(), static_cast<std::streamsize>(row.size()))) return DataLoss(path + ": truncated data");
      for (std::size_t i = 0; i < nf; ++i) v[i] = read_binary_value(row.data() + offsets[i], h.fields[i]);
      out.push_back({static_cast<float>(v[ix]), static_cast<float>(v[iy]), static_cast<float>(v[iz]),
                     ii >= 0 ? static_cast<float>(v[ii]) : 0.0f});
    }
  } else {
    std::string line;
    std::uint64_t n = 0;
    while (n < h.points && std::getline(in, line)) {
      if (line.empty() || line == "\r") continue;
      std::istringstream fields(line);
      for (std::size_t i = 0; i < nf; ++i) {
        if (!(fields >> v[i])) {
          return InvalidArgument(path + ": point " + std::to_string(n) + ": expected " + std::to_string(nf) + " values");
        }
      }
      out.push_back({static_cast<float>(v[ix]), static_cast<float>(v[iy]), static_cast<float>(v[iz]),
                     ii >= 0 ? static_cast<float>(v[ii]) : 0.0f});
      ++n;
    }
    if (n != h.points) {
      return DataLoss(path + ": header says " + std::to_string(h.points) + " points, found " + std::to_string(n));
    }
  }
  return out;
}

}  // namespace fleetmap::dataset
