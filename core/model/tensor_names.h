// THE definition of the tensor names and shapes of a weights file (C++ side),
// mirroring training/rigless_train/tensor_names.py; tensor_names_test runs the
// Python list for several configs and compares. docs/weights-format.md
// documents the same list.
//
// Naming: <mlp>.lin{l}.weight (out×in), <mlp>.lin{l}.bias (out),
// <mlp>.bn{l}.{weight,bias,running_mean,running_var} (out), raw (not folded).
// Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/model/model_config.h"

namespace rigless {

struct TensorSpec {
  std::string name;
  std::vector<int64_t> shape;  // row-major; [out, in] for Linear weights

  bool operator==(const TensorSpec&) const = default;
};

// Prefixes of the two trunks and the heads (what the network reads).
inline constexpr std::string_view kPredictorTrunk = "predictor.trunk";
inline constexpr std::string_view kEncoderTrunk = "encoder.trunk";

// "<trunk>.gcu<g>" (the EdgeConv is "<...>.edge", the MLP "<...>.mlp").
std::string GcuPrefix(std::string_view trunk, int layer);

// Every tensor of a weights file for `config`, in file order.
std::vector<TensorSpec> ExpectedTensors(const ModelConfig& config);

}  // namespace rigless
