// Numeric CSV files of the dataset (imu.csv, gnss.csv, ...): a header line of
// column names, then one row of numbers per line. Readers check the header
// and every value, and name `file:line` in every error, because these files
// are also written by hand and by other tools.
#pragma once

#include <cstddef>
#include <cstdio>
#include <string>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap::dataset {

struct CsvColumn {
  std::string name;
  const char* format = "%.9g";  // printf format of one value
};

// Streams rows to a file. Output is a pure function of the values (fixed
// printf formats), so the same rows give the same bytes.
class CsvWriter {
 public:
  static Result<CsvWriter> create(const std::string& path, std::vector<CsvColumn> columns);
  CsvWriter(CsvWriter&& other) noexcept;
  CsvWriter& operator=(CsvWriter&& other) noexcept;
  CsvWriter(const CsvWriter&) = delete;
  CsvWriter& operator=(const CsvWriter&) = delete;
  ~CsvWriter();

  // `values` holds one number per column.
  Status append(const double* values);
  Status finish();
  std::size_t rows() const { return rows_; }

 private:
  CsvWriter() = default;
  std::FILE* file_ = nullptr;
  std::string path_;
  std::vector<CsvColumn> columns_;
  std::string line_;
  std::size_t rows_ = 0;
};

// A whole numeric CSV in memory, row-major.
struct NumericTable {
  std::vector<std::string> columns;
  std::vector<double> values;
  std::size_t rows = 0;
  double at(std::size_t row, std::size_t col) const { return values[row * columns.size() + col]; }
};

struct CsvReadOptions {
  // Column 0 is a time stamp that must be finite and strictly increasing.
  bool first_column_is_increasing_stamp = true;
};

// Reads `path`, requiring exactly `expected_columns` in the header (in order).
// Errors: kNotFound for a missing file; kInvalidArgument "path:line: ..." for a
// wrong header, a wrong field count, text that is not a number, NaN/inf, or a
// stamp that does not increase.
Result<NumericTable> read_numeric_csv(const std::string& path, const std::vector<std::string>& expected_columns,
                                      const CsvReadOptions& options = {});

}  // namespace fleetmap::dataset
