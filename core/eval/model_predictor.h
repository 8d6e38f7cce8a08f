// Predictors that run the network through the Retargeter (core/retarget):
// "model" (the full method) and "analytic" (the model's predicted parts with the
// analytic source transforms Tˢ applied to the target: no decoder), the
// baselines of docs/EVALUATION.md. Both report predicted parts (argmax of W)
// for part consistency.
#pragma once

#include <filesystem>
#include <memory>

#include "absl/status/statusor.h"
#include "core/eval/predictor.h"

namespace rigless {

// Loads the weights at `weights` (errors: those of PoseTransferNetwork::Load).
// Prepared rest meshes are cached by file path for the predictor's lifetime, so
// a character shared by many cases is prepared once.
absl::StatusOr<std::unique_ptr<Predictor>> MakeModelPredictor(const std::filesystem::path& weights,
                                                              bool use_decoder);

}  // namespace rigless
