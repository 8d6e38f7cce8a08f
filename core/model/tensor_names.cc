#include "core/model/tensor_names.h"

#include "absl/strings/str_cat.h"

namespace rigless {
namespace {

constexpr const char* kBatchNormFields[] = {"weight", "bias", "running_mean", "running_var"};

void AddLinear(const std::string& prefix, int in, int out, std::vector<TensorSpec>* specs) {
  specs->push_back({absl::StrCat(prefix, ".weight"), {out, in}});
  specs->push_back({absl::StrCat(prefix, ".bias"), {out}});
}

// MLP[w0, w1, ...]: lin{l} (w_{l+1}×w_l) then bn{l} (w_{l+1}).
void AddMlp(const std::string& prefix, const std::vector<int>& widths,
            std::vector<TensorSpec>* specs) {
  for (size_t l = 0; l + 1 < widths.size(); ++l) {
    AddLinear(absl::StrCat(prefix, ".lin", l), widths[l], widths[l + 1], specs);
    for (const char* field : kBatchNormFields) {
      specs->push_back({absl::StrCat(prefix, ".bn", l, ".", field), {widths[l + 1]}});
    }
  }
}

void AddTrunk(const std::string& trunk, const ModelConfig& c, std::vector<TensorSpec>* specs) {
  int c_in = c.in_features;
  for (size_t g = 0; g < c.trunk_widths.size(); ++g) {
    const int c_out = c.trunk_widths[g];
    const std::string gcu = GcuPrefix(trunk, static_cast<int>(g));
    AddMlp(absl::StrCat(gcu, ".edge"), {2 * c_in, c_out, c_out}, specs);
    AddMlp(absl::StrCat(gcu, ".mlp"), {c_out, c_out}, specs);
    c_in = c_out;
  }
}

}  // namespace

std::string GcuPrefix(std::string_view trunk, int layer) {
  return absl::StrCat(std::string(trunk), ".gcu", layer);
}

std::vector<TensorSpec> ExpectedTensors(const ModelConfig& c) {
  std::vector<TensorSpec> specs;
  const auto& [p0, p1, p2] = c.predictor_widths;
  AddTrunk(std::string(kPredictorTrunk), c, &specs);
  if (c.predictor_global_width > 0) {
    AddMlp("predictor.global_mlp", {c.trunk_out(), c.predictor_global_width}, &specs);
  }
  AddMlp("predictor.mlp0", {c.trunk_out() + c.predictor_global_width, p0}, &specs);
  AddMlp("predictor.mlp1", {p0, p1, p2}, &specs);
  AddLinear("predictor.out", p2, c.num_parts, &specs);
  AddTrunk(std::string(kEncoderTrunk), c, &specs);
  AddMlp("encoder.local_mlp", {c.trunk_out(), c.encoder_local_width}, &specs);
  AddMlp("encoder.global_mlp", {c.trunk_out(), c.encoder_global_width}, &specs);
  AddMlp("encoder.part", {c.encoder_out(), c.part_code_width}, &specs);
  std::vector<int> dec = {c.decoder_in()};
  dec.insert(dec.end(), c.decoder_widths.begin(), c.decoder_widths.end());
  dec.push_back(7);
  for (size_t l = 0; l + 1 < dec.size(); ++l) {
    AddLinear(absl::StrCat("decoder.lin", l), dec[l], dec[l + 1], &specs);
  }
  return specs;
}

}  // namespace rigless
