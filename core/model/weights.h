// Loading a `rigless-weights` file (docs/weights-format.md): a safetensors
// container whose metadata names the format, version, architecture and the
// ModelConfig, and whose tensors are exactly ExpectedTensors(config).
//
// ModelWeights is immutable after loading and safe to share between threads;
// PoseTransferNetwork (network.h) folds it into its inference form.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "core/model/model_config.h"
#include "core/model/safetensors.h"

namespace rigless {

inline constexpr std::string_view kWeightsFormat = "rigless-weights";
// The only format_version this reader understands.
inline constexpr std::string_view kWeightsFormatVersion = "1";
inline constexpr std::string_view kArchitecture = "skeleton-free-pose-transfer";

struct ModelWeights {
  ModelConfig config;
  SafetensorsFile file;  // validated: every expected tensor present, F32, right shape

  // A validated tensor as a row-major matrix (1-D tensors as one row).
  // Precondition: `name` is one of ExpectedTensors(config) (else NotFound).
  absl::StatusOr<RowMatrixXf> Tensor(std::string_view name) const { return file.FloatMatrix(name); }
};

// Reads and validates a weights file. Errors (messages name the file):
//   NotFound         the file cannot be opened;
//   InvalidArgument  any container error of SafetensorsFile; metadata `format`
//                    is not "rigless-weights"; `format_version` is not one this
//                    reader knows (the message names the file's and the
//                    supported version); `architecture` differs; `model_config`
//                    is missing or invalid (ParseModelConfig); a tensor is
//                    missing, unknown, not F32 or wrongly shaped (the message
//                    names the tensor and the expected vs actual shape).
absl::StatusOr<ModelWeights> LoadWeights(const std::filesystem::path& path);
// The same on a file's bytes in memory; `what` names them in messages (LoadWeights passes
// the path). Errors: as LoadWeights but never NotFound.
absl::StatusOr<ModelWeights> ParseWeights(std::string bytes, std::string_view what);
// The same checks on an already parsed container.
absl::StatusOr<ModelWeights> ValidateWeights(SafetensorsFile file);

}  // namespace rigless
