// A strict reader of safetensors files (docs/weights-format.md §Container):
// the container of weights files and golden files.
//
// Layout: u64 little-endian header length L, L bytes of UTF-8 JSON, then the
// tensor bytes (little-endian, row-major). The reader rejects everything the
// format page lists: a file < 8 bytes, L > 100 MiB or beyond the file, a header
// that is not a JSON object, an entry without exactly dtype/shape/data_offsets,
// unknown dtypes, negative or non-integer dims, offsets outside the data
// section, a byte range that does not match the shape, gaps, overlaps or
// trailing bytes, and `__metadata__` values that are not strings.
//
// A SafetensorsFile owns its bytes; it is immutable after parsing and safe to
// read from many threads.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "core/base/matrix.h"

namespace rigless {

enum class DType { kF64, kF32, kF16, kI64, kI32, kI16, kI8, kU8, kBool };

// "F32", "I32", ... (the header spelling).
std::string_view DTypeName(DType dtype);

struct TensorEntry {
  DType dtype = DType::kF32;
  std::vector<int64_t> shape;  // [] for a scalar
  int64_t begin = 0;           // byte range in the data section
  int64_t end = 0;

  int64_t num_elements() const;
};

// Largest header the reader accepts (a corrupt length field is rejected before
// allocating).
inline constexpr uint64_t kMaxSafetensorsHeaderBytes = 100ull * 1024 * 1024;

class SafetensorsFile {
 public:
  // Reads and validates `path`. Errors: NotFound if it cannot be opened;
  // InvalidArgument (message names the file and the field) for the cases above.
  static absl::StatusOr<SafetensorsFile> Read(const std::filesystem::path& path);
  // The same checks on bytes in memory; `what` names them in messages.
  static absl::StatusOr<SafetensorsFile> Parse(std::string bytes, std::string_view what);

  // File name (or `what`) for messages.
  const std::string& what() const { return what_; }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  const std::map<std::string, TensorEntry>& tensors() const { return tensors_; }
  // nullptr if absent.
  const TensorEntry* Find(std::string_view name) const;
  // Raw bytes of a tensor (little-endian, row-major).
  const char* Data(const TensorEntry& entry) const {
    return bytes_.data() + data_start_ + entry.begin;
  }

  // An F32 tensor as a row-major matrix: 2-D as is, 1-D as one row.
  // Errors: NotFound if absent; InvalidArgument if it is not F32 or has > 2 dims.
  absl::StatusOr<RowMatrixXf> FloatMatrix(std::string_view name) const;
  // An I32 tensor of 1 or 2 dims likewise.
  absl::StatusOr<RowMatrixXi> Int32Matrix(std::string_view name) const;

 private:
  SafetensorsFile() = default;

  std::string what_;
  std::string bytes_;
  int64_t data_start_ = 0;
  std::map<std::string, std::string> metadata_;
  std::map<std::string, TensorEntry> tensors_;
};

}  // namespace rigless
