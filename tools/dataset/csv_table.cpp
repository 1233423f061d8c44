#include "tools/dataset/csv_table.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <utility>

namespace fleetmap::dataset {

namespace {

std::string trim(const std::string& s) {
  std::size_t b = 0, e = s.size();
  while (b < e && (s[b] == ' ' || s[b] == '\t' || s[b] == '\r')) ++b;
  while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r')) --e;
  return s.substr(b, e - b);
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    out.push_back(trim(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start)));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace

Result<CsvWriter> CsvWriter::create(const std::string& path, std::vector<CsvColumn> columns) {
  if (columns.empty()) return InvalidArgument("csv writer: no columns");
  CsvWriter w;
  w.file_ = std::fopen(path.c_str(), "wb");
  if (w.file_ == nullptr) return Unavailable("cannot create " + path + ": " + std::strerror(errno));
  w.path_ = path;
  w.columns_ = std::move(columns);
  std::string header;
  for (std::size_t i = 0; i < w.columns_.size(); ++i) {
    if (i > 0) header += ',';
    header += w.columns_[i].name;
  }
  header += '\n';
  if (std::fwrite(header.data(), 1, header.size(), w.file_) != header.size()) {
    return Unavailable("cannot write " + path);
  }
  return w;
}

CsvWriter::CsvWriter(CsvWriter&& o) noexcept { *this = std::move(o); }

CsvWriter& CsvWriter::operator=(CsvWriter&& o) noexcept {
  if (this != &o) {
    if (file_ != nullptr) std::fclose(file_);
    file_ = std::exchange(o.file_, nullptr);
    path_ = std::move(o.path_);
    columns_ = std::move(o.columns_);
    line_ = std::move(o.line_);
    rows_ = o.rows_;
  }
  return *this;
}

CsvWriter::~CsvWriter() {
  if (file_ != nullptr) std::fclose(file_);
}

Status CsvWriter::append(const double* values) {
  if (file_ == nullptr) return FailedPrecondition(path_ + ": writer is finished");
  line_.clear();
  char buf[64];
  for (std::size_t i = 0; i < columns_.size(); ++i) {
    if (!std::isfinite(values[i])) {
      return InvalidArgument(path_ + ": row " + std::to_string(rows_ + 1) + " column " + columns_[i].name +
                             " is not finite");
    }
    if (i > 0) line_ += ',';
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wformat-nonliteral"
    const int n = std::snprintf(buf, sizeof buf, columns_[i].format, values[i]);
#pragma GCC diagnostic pop
    if (n < 0 || static_cast<std::size_t>(n) >= sizeof buf) return Internal(path_ + ": value does not format");
    line_.append(buf, static_cast<std::size_t>(n));
  }
  line_ += '\n';
  if (std::fwrite(line_.data(), 1, line_.size(), file_) != line_.size()) {
    return Unavailable("cannot write " + path_);
  }
  ++rows_;
  return Status::Ok();
}

Status CsvWriter::finish() {
  if (file_ == nullptr) return FailedPrecondition(path_ + ": writer is already finished");
  const bool ok = std::fclose(file_) == 0;
  file_ = nullptr;
  if (!ok) return Unavailable("cannot close " + path_);
  return Status::Ok();
}

Result<NumericTable> read_numeric_csv(const std::string& path, const std::vector<std::string>& expected_columns,
                                      const CsvReadOptions& options) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot open " + path);
  NumericTable table;
  std::string line;
  std::size_t line_no = 0;
  if (!std::getline(in, line)) return InvalidArgument(path + ":1: empty file (expected a header line)");
  ++line_no;
  table.columns = split(line);
  if (table.columns != expected_columns) {
    std::string expected;
    for (std::size_t i = 0; i < expected_columns.size(); ++i) expected += (i ? "," : "") + expected_columns[i];
    return InvalidArgument(path + ":1: header is '" + trim(line) + "', expected '" + expected + "'");
  }
  const std::size_t n = expected_columns.size();
  while (std::getline(in, line)) {
    ++line_no;
    const std::string where = path + ":" + std::to_string(line_no) + ": ";
    if (trim(line).empty()) continue;
    const std::vector<std::string> fields = split(line);
    if (fields.size() != n) {
      return InvalidArgument(where + "expected " + std::to_string(n) + " fields, got " + std::to_string(fields.size()));
    }
    for (std::size_t c = 0; c < n; ++c) {
      const char* begin = fields[c].c_str();
      char* end = nullptr;
      errno = 0;
      const double v = std::strtod(begin, &end);
      if (fields[c].empty() || end != begin + fields[c].size() || errno == ERANGE) {
        return InvalidArgument(where + "column " + expected_columns[c] + ": '" + fields[c] + "' is not a number");
      }
      if (!std::isfinite(v)) return InvalidArgument(where + "column " + expected_columns[c] + " is not finite");
      table.values.push_back(v);
    }
    if (options.first_column_is_increasing_stamp && table.rows > 0) {
      const double prev = table.values[(table.rows - 1) * n];
      const double now = table.values[table.rows * n];
      if (!(now > prev)) {
        return InvalidArgument(where + "stamp " + fields[0] + " does not increase (previous row " +
                               std::to_string(prev) + ")");
      }
    }
    ++table.rows;
  }
  return table;
}

}  // namespace fleetmap::dataset
