// Hyper-parameters of the pose-transfer network (docs/weights-format.md,
// `model_config`), mirroring training/rigless_train/config.py field by field.
//
// A weights file stores its ModelConfig as a JSON object; ParseModelConfig
// rebuilds it and rejects unknown or missing fields, so a file written by a
// newer trainer with an extra hyper-parameter is refused instead of silently
// run with the wrong architecture. Plain value type; thread-safe to share.
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace rigless {

// Defaults are the paper's widths (config.PAPER in Python).
struct ModelConfig {
  int num_parts = 40;                                     // K, columns of the skinning matrix W
  int in_features = 6;                                    // [position(3), unit normal(3)]
  std::vector<int> trunk_widths = {64, 128, 256};         // GCU output widths; T = their sum
  std::array<int, 3> predictor_widths = {256, 256, 128};  // skinning head [p0, p1, p2]
  // Width of the predictor's global code (max over vertices of the trunk output, an MLP,
  // broadcast and concatenated before the head); 0 = none. Optional in a file.
  int predictor_global_width = 0;
  int encoder_local_width = 256;                      // L
  int encoder_global_width = 256;                     // G
  int part_code_width = 128;                          // P, width of a part code Z
  std::vector<int> decoder_widths = {256, 128, 128};  // hidden widths; input 2P+7, output 7
  bool decoder_residual = true;                       // decoder predicts a residual over T^s
  double bn_eps = 1e-5;                               // BatchNorm ε (all layers)
  double bn_momentum = 0.1;                           // training only
  double part_weight_eps = 1e-8;                      // ε in H_ik = W_ik / (Σ_j W_jk + ε)
  int proxy_face_budget = 5000;                       // meshes above this run on a proxy
  // The part template (docs/parts.md), empty for a model without one: parent part of each
  // part (-1 = root) and its name. A part the source lacks moves with its nearest ancestor
  // the source has (AttachAbsentParts in core/skinning/articulation.h). Optional in a file.
  std::vector<int> part_parents;
  std::vector<std::string> part_names;
  // W is diffused this many times over the rest mesh's graph after the softmax (each step:
  // the mean of a vertex's row and its neighbours'). 0 = off. Optional in a file.
  int weight_smoothing_steps = 0;

  int trunk_out() const;  // T = Σ trunk_widths
  int encoder_out() const { return encoder_local_width + encoder_global_width; }  // L + G
  int decoder_in() const { return 2 * part_code_width + 7; }

  bool operator==(const ModelConfig&) const = default;
};

// Parses the `model_config` JSON object of a weights file.
// Errors: InvalidArgument if the text is not a JSON object, a field is unknown
// or missing (the message lists them and the known fields; part_parents,
// part_names, weight_smoothing_steps and predictor_global_width may be absent), has the wrong JSON
// type, a width or count is not positive, in_features is not 6 (the features
// of core/preprocess/features.h), an ε is negative, part_parents or part_names
// are non-empty but not num_parts long, or part_parents is not a forest (a
// parent outside [-1, num_parts) or a cycle).
absl::StatusOr<ModelConfig> ParseModelConfig(std::string_view json);

// The JSON object ParseModelConfig reads back (keys sorted, as Python's
// ModelConfig.to_json writes them).
std::string ModelConfigToJson(const ModelConfig& config);

// Floating-point operations (2 × multiply-adds) of the encoder's GEMMs for one mesh of
// `vertices` vertices and `edges` directed graph edges, with the EdgeConv first layer split
// into per-vertex products (core/model/layers.h). What benchmarks divide by time for GFLOP/s.
double EncoderFlops(const ModelConfig& config, double vertices, double edges);

}  // namespace rigless
