#include "core/model/weights.h"

#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/base/status_macros.h"
#include "core/model/tensor_names.h"

namespace rigless {
namespace {

std::string ShapeString(const std::vector<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ", "), "]");
}

absl::Status CheckMetadata(const SafetensorsFile& file, const std::string& key,
                           const std::string& want) {
  auto it = file.metadata().find(key);
  if (it == file.metadata().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat(file.what(), ": metadata has no '", key, "' (expected '", want, "')"));
  }
  if (it->second != want) {
    if (key == "format_version") {
      return absl::InvalidArgumentError(
          absl::StrCat(file.what(), ": weights format_version '", it->second,
                       "' is not supported; this build reads format_version '", want,
                       "' (use a matching rigless build or re-export the weights)"));
    }
    return absl::InvalidArgumentError(absl::StrCat(file.what(), ": metadata '", key, "' is '",
                                                   it->second, "', expected '", want, "'"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<ModelWeights> ValidateWeights(SafetensorsFile file) {
  RIGLESS_RETURN_IF_ERROR(CheckMetadata(file, "format", std::string(kWeightsFormat)));
  RIGLESS_RETURN_IF_ERROR(
      CheckMetadata(file, "format_version", std::string(kWeightsFormatVersion)));
  RIGLESS_RETURN_IF_ERROR(CheckMetadata(file, "architecture", std::string(kArchitecture)));
  auto config_it = file.metadata().find("model_config");
  if (config_it == file.metadata().end()) {
    return absl::InvalidArgumentError(absl::StrCat(file.what(), ": metadata has no model_config"));
  }
  absl::StatusOr<ModelConfig> config = ParseModelConfig(config_it->second);
  if (!config.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(file.what(), ": ", config.status().message()));
  }
  const std::vector<TensorSpec> expected = ExpectedTensors(*config);
  std::set<std::string_view> expected_names;
  std::vector<std::string> missing, unknown;
  for (const TensorSpec& spec : expected) {
    expected_names.insert(spec.name);
    if (file.Find(spec.name) == nullptr) missing.push_back(spec.name);
  }
  for (const auto& [name, entry] : file.tensors()) {
    if (!expected_names.contains(name)) unknown.push_back(name);
  }
  if (!missing.empty() || !unknown.empty()) {
    const auto first = [](const std::vector<std::string>& v) {
      return absl::StrJoin(v.begin(), v.begin() + std::min<size_t>(v.size(), 5), ", ");
    };
    return absl::InvalidArgumentError(absl::StrCat(
        file.what(), ": ", missing.size(), " missing tensor(s) [", first(missing), "], ",
        unknown.size(), " unknown tensor(s) [", first(unknown),
        "] for the file's model_config (was it written by a different trainer version?)"));
  }
  for (const TensorSpec& spec : expected) {
    const TensorEntry& t = *file.Find(spec.name);
    if (t.dtype != DType::kF32 || t.shape != spec.shape) {
      return absl::InvalidArgumentError(absl::StrCat(
          file.what(), ": tensor '", spec.name, "' is ", std::string(DTypeName(t.dtype)), " ",
          ShapeString(t.shape), ", expected F32 ", ShapeString(spec.shape)));
    }
  }
  return ModelWeights{*std::move(config), std::move(file)};
}

absl::StatusOr<ModelWeights> ParseWeights(std::string bytes, std::string_view what) {
  RIGLESS_ASSIGN_OR_RETURN(SafetensorsFile file, SafetensorsFile::Parse(std::move(bytes), what));
  return ValidateWeights(std::move(file));
}

absl::StatusOr<ModelWeights> LoadWeights(const std::filesystem::path& path) {
  // SafetensorsFile::Read reads the bytes and hands them to Parse, as ParseWeights does.
  RIGLESS_ASSIGN_OR_RETURN(SafetensorsFile file, SafetensorsFile::Read(path));
  return ValidateWeights(std::move(file));
}

}  // namespace rigless
