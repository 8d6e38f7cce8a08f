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
// a character shared by many cases is prepared once. `refine_iterations` > 0
// refines the part transforms on the target proxy before LBS
// (TransferOptions::refine, core/retarget/refine.h, its other options at their
// defaults); the name then reads "model+refineN:WEIGHTS". InvalidArgument
// when refine_iterations < 0.
absl::StatusOr<std::unique_ptr<Predictor>> MakeModelPredictor(const std::filesystem::path& weights,
                                                              bool use_decoder,
                                                              int refine_iterations = 0);

}  // namespace rigless
