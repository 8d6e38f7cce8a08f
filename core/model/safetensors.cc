#include "core/model/safetensors.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace rigless {
namespace {

static_assert(std::endian::native == std::endian::little,
              "safetensors data is little-endian; this reader copies it as is");

using nlohmann::json;

struct DTypeInfo {
  std::string_view name;
  DType dtype;
  int bytes;
};
constexpr DTypeInfo kDTypes[] = {
    {"F64", DType::kF64, 8}, {"F32", DType::kF32, 4}, {"F16", DType::kF16, 2},
    {"I64", DType::kI64, 8}, {"I32", DType::kI32, 4}, {"I16", DType::kI16, 2},
    {"I8", DType::kI8, 1},   {"U8", DType::kU8, 1},   {"BOOL", DType::kBool, 1}};

const DTypeInfo& Info(DType dtype) {
  for (const DTypeInfo& info : kDTypes) {
    if (info.dtype == dtype) return info;
  }
  return kDTypes[1];
}

std::string ShapeString(const std::vector<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ", "), "]");
}

absl::StatusOr<int64_t> NonNegative(const json& v, const std::string& what) {
  if (!v.is_number_integer() || v.get<int64_t>() < 0 ||
      (v.is_number_unsigned() && v.get<uint64_t>() > (uint64_t{1} << 62))) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " must be a non-negative integer, got ", v.dump()));
  }
  return v.get<int64_t>();
}

}  // namespace

std::string_view DTypeName(DType dtype) { return Info(dtype).name; }

int64_t TensorEntry::num_elements() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

absl::StatusOr<SafetensorsFile> SafetensorsFile::Read(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open safetensors file ", path.string()));
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return Parse(std::move(buffer).str(), path.string());
}

absl::StatusOr<SafetensorsFile> SafetensorsFile::Parse(std::string bytes, std::string_view what) {
  const auto error = [&](auto&&... parts) {
    return absl::InvalidArgumentError(absl::StrCat(std::string(what), ": ", parts...));
  };
  const uint64_t size = bytes.size();
  if (size < 8) return error(size, " bytes, shorter than the 8-byte header length");
  uint64_t length = 0;
  std::memcpy(&length, bytes.data(), 8);
  if (length > kMaxSafetensorsHeaderBytes || 8 + length > size) {
    return error("header length ", length, " exceeds the file (", size, " bytes) or the ",
                 kMaxSafetensorsHeaderBytes, "-byte limit (truncated or not a safetensors file)");
  }
  const json header = json::parse(bytes.begin() + 8, bytes.begin() + 8 + length, nullptr,
                                  /*allow_exceptions=*/false);
  if (header.is_discarded()) return error("header is not valid UTF-8 JSON");
  if (!header.is_object()) return error("header must be a JSON object");

  SafetensorsFile file;
  file.what_ = std::string(what);
  file.data_start_ = static_cast<int64_t>(8 + length);
  const int64_t data_size = static_cast<int64_t>(size - 8 - length);
  for (const auto& [name, entry] : header.items()) {
    if (name == "__metadata__") {
      if (!entry.is_object()) return error("__metadata__ must be an object of strings");
      for (const auto& [key, value] : entry.items()) {
        if (!value.is_string()) {
          return error("__metadata__ value of '", key, "' is not a string: ", value.dump());
        }
        file.metadata_[key] = value.get<std::string>();
      }
      continue;
    }
    const std::string where = absl::StrCat("tensor '", name, "'");
    if (!entry.is_object() || entry.size() != 3 || !entry.contains("dtype") ||
        !entry.contains("shape") || !entry.contains("data_offsets")) {
      return error(where, " must have exactly dtype, shape and data_offsets, got ",
                   entry.dump().substr(0, 200));
    }
    TensorEntry t;
    const json& dtype = entry.at("dtype");
    const DTypeInfo* info = nullptr;
    if (dtype.is_string()) {
      for (const DTypeInfo& candidate : kDTypes) {
        if (candidate.name == dtype.get<std::string>()) info = &candidate;
      }
    }
    if (info == nullptr) {
      return error(where, " has unknown dtype ", dtype.dump(),
                   " (known: F64, F32, F16, I64, I32, I16, I8, U8, BOOL)");
    }
    t.dtype = info->dtype;
    const json& shape = entry.at("shape");
    if (!shape.is_array()) return error(where, " shape must be an array, got ", shape.dump());
    int64_t elements = 1;
    for (const json& dim : shape) {
      absl::StatusOr<int64_t> d = NonNegative(dim, absl::StrCat(where, " dimension"));
      if (!d.ok()) return error(d.status().message());
      if (*d != 0 && elements > (int64_t{1} << 40) / *d) return error(where, " is too large");
      elements *= *d;
      t.shape.push_back(*d);
    }
    const json& offsets = entry.at("data_offsets");
    if (!offsets.is_array() || offsets.size() != 2) {
      return error(where, " data_offsets must be [begin, end], got ", offsets.dump());
    }
    absl::StatusOr<int64_t> begin = NonNegative(offsets[0], absl::StrCat(where, " data_offsets"));
    absl::StatusOr<int64_t> end = NonNegative(offsets[1], absl::StrCat(where, " data_offsets"));
    if (!begin.ok()) return error(begin.status().message());
    if (!end.ok()) return error(end.status().message());
    if (*begin > *end || *end > data_size) {
      return error(where, " data_offsets [", *begin, ", ", *end,
                   ") lie outside the data section of ", data_size, " bytes (truncated file?)");
    }
    if (*end - *begin != elements * info->bytes) {
      return error(where, " has ", *end - *begin, " bytes but shape ", ShapeString(t.shape), " ",
                   std::string(info->name), " needs ", elements * info->bytes);
    }
    t.begin = *begin;
    t.end = *end;
    file.tensors_.emplace(name, std::move(t));
  }
  // The tensors must tile the data section: no gaps, overlaps or trailing bytes.
  std::vector<std::pair<int64_t, const std::string*>> order;
  for (const auto& [name, t] : file.tensors_) order.emplace_back(t.begin, &name);
  std::sort(order.begin(), order.end());
  int64_t cursor = 0;
  for (const auto& [begin, name] : order) {
    const TensorEntry& t = file.tensors_.at(*name);
    if (t.begin != cursor) {
      return error("tensor '", *name, "' starts at byte ", t.begin,
                   " of the data section, expected ", cursor,
                   t.begin > cursor ? " (gap)" : " (overlaps the previous tensor)");
    }
    cursor = t.end;
  }
  if (cursor != data_size) {
    return error("tensors end at byte ", cursor, " but the data section has ", data_size,
                 " bytes (trailing bytes)");
  }
  file.bytes_ = std::move(bytes);
  return file;
}

const TensorEntry* SafetensorsFile::Find(std::string_view name) const {
  auto it = tensors_.find(std::string(name));
  return it == tensors_.end() ? nullptr : &it->second;
}

namespace {

template <typename Matrix>
absl::StatusOr<Matrix> CopyMatrix(const SafetensorsFile& file, std::string_view name, DType want) {
  const TensorEntry* t = file.Find(name);
  if (t == nullptr) {
    return absl::NotFoundError(absl::StrCat(file.what(), ": no tensor '", std::string(name), "'"));
  }
  if (t->dtype != want || t->shape.size() > 2) {
    return absl::InvalidArgumentError(
        absl::StrCat(file.what(), ": tensor '", std::string(name), "' is ",
                     std::string(DTypeName(t->dtype)), " ", ShapeString(t->shape), ", expected ",
                     std::string(DTypeName(want)), " with 1 or 2 dimensions"));
  }
  const int64_t rows = t->shape.size() == 2 ? t->shape[0] : 1;
  const int64_t cols = t->shape.empty() ? 1 : t->shape.back();
  Matrix m(rows, cols);
  if (m.size() > 0) std::memcpy(m.data(), file.Data(*t), t->end - t->begin);
  return m;
}

}  // namespace

absl::StatusOr<RowMatrixXf> SafetensorsFile::FloatMatrix(std::string_view name) const {
  return CopyMatrix<RowMatrixXf>(*this, name, DType::kF32);
}

absl::StatusOr<RowMatrixXi> SafetensorsFile::Int32Matrix(std::string_view name) const {
  return CopyMatrix<RowMatrixXi>(*this, name, DType::kI32);
}

}  // namespace rigless
