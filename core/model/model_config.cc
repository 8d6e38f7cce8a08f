#include "core/model/model_config.h"

#include <nlohmann/json.hpp>
#include <numeric>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace rigless {
namespace {

using nlohmann::json;

constexpr std::array<const char*, 13> kFields = {"bn_eps",
                                                 "bn_momentum",
                                                 "decoder_residual",
                                                 "decoder_widths",
                                                 "encoder_global_width",
                                                 "encoder_local_width",
                                                 "in_features",
                                                 "num_parts",
                                                 "part_code_width",
                                                 "part_weight_eps",
                                                 "predictor_widths",
                                                 "proxy_face_budget",
                                                 "trunk_widths"};
// Added later (the part template, docs/parts.md): files written before them lack them.
constexpr std::array<const char*, 4> kOptionalFields = {
    "part_names", "part_parents", "predictor_global_width", "weight_smoothing_steps"};

absl::Status FieldError(std::string_view field, std::string_view what) {
  return absl::InvalidArgumentError(
      absl::StrCat("model_config field '", std::string(field), "' ", std::string(what)));
}

absl::StatusOr<int> PositiveInt(const json& object, std::string_view field) {
  const json& v = object.at(std::string(field));
  if (!v.is_number_integer())
    return FieldError(field, absl::StrCat("must be an integer, got ", v.dump()));
  const int64_t value = v.get<int64_t>();
  if (value <= 0 || value > (1 << 20)) {
    return FieldError(field, absl::StrCat("must be in [1, 2^20], got ", value));
  }
  return static_cast<int>(value);
}

absl::StatusOr<std::vector<int>> PositiveInts(const json& object, std::string_view field) {
  const json& v = object.at(std::string(field));
  if (!v.is_array() || v.empty()) {
    return FieldError(field, absl::StrCat("must be a non-empty array of integers, got ", v.dump()));
  }
  std::vector<int> out;
  for (const json& item : v) {
    if (!item.is_number_integer() || item.get<int64_t>() <= 0 || item.get<int64_t>() > (1 << 20)) {
      return FieldError(field, absl::StrCat("must hold integers in [1, 2^20], got ", v.dump()));
    }
    out.push_back(item.get<int>());
  }
  return out;
}

absl::StatusOr<double> NonNegativeNumber(const json& object, std::string_view field) {
  const json& v = object.at(std::string(field));
  if (!v.is_number() || !(v.get<double>() >= 0)) {
    return FieldError(field, absl::StrCat("must be a number >= 0, got ", v.dump()));
  }
  return v.get<double>();
}

absl::Status ParsePartTemplate(const json& object, ModelConfig& c) {
  if (object.contains("predictor_global_width")) {
    const json& v = object.at("predictor_global_width");
    if (!v.is_number_integer() || v.get<int64_t>() < 0 || v.get<int64_t>() > (1 << 20)) {
      return FieldError("predictor_global_width",
                        absl::StrCat("must be an integer in [0, 2^20], got ", v.dump()));
    }
    c.predictor_global_width = v.get<int>();
  }
  if (object.contains("weight_smoothing_steps")) {
    const json& v = object.at("weight_smoothing_steps");
    if (!v.is_number_integer() || v.get<int64_t>() < 0 || v.get<int64_t>() > 1000) {
      return FieldError("weight_smoothing_steps",
                        absl::StrCat("must be an integer in [0, 1000], got ", v.dump()));
    }
    c.weight_smoothing_steps = v.get<int>();
  }
  if (object.contains("part_names")) {
    const json& v = object.at("part_names");
    if (!v.is_array()) return FieldError("part_names", "must be an array of strings");
    for (const json& name : v) {
      if (!name.is_string()) return FieldError("part_names", "must be an array of strings");
      c.part_names.push_back(name.get<std::string>());
    }
    if (!c.part_names.empty() && static_cast<int>(c.part_names.size()) != c.num_parts) {
      return FieldError("part_names", absl::StrCat("has ", c.part_names.size(),
                                                   " names for num_parts ", c.num_parts));
    }
  }
  if (object.contains("part_parents")) {
    const json& v = object.at("part_parents");
    if (!v.is_array()) return FieldError("part_parents", "must be an array of integers");
    for (const json& p : v) {
      if (!p.is_number_integer() || p.get<int64_t>() < -1 || p.get<int64_t>() >= c.num_parts) {
        return FieldError("part_parents",
                          absl::StrCat("must hold integers in [-1, num_parts), got ", p.dump()));
      }
      c.part_parents.push_back(p.get<int>());
    }
    if (!c.part_parents.empty()) {
      if (static_cast<int>(c.part_parents.size()) != c.num_parts) {
        return FieldError("part_parents", absl::StrCat("has ", c.part_parents.size(),
                                                       " entries for num_parts ", c.num_parts));
      }
      for (int k = 0; k < c.num_parts; ++k) {
        int steps = 0;
        for (int a = c.part_parents[k]; a >= 0; a = c.part_parents[a]) {
          if (++steps > c.num_parts) {
            return FieldError("part_parents", absl::StrCat("has a cycle through part ", k));
          }
        }
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

int ModelConfig::trunk_out() const {
  return std::accumulate(trunk_widths.begin(), trunk_widths.end(), 0);
}

absl::StatusOr<ModelConfig> ParseModelConfig(std::string_view text) {
  const json object = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!object.is_object()) {
    return absl::InvalidArgumentError(absl::StrCat("model_config is not a JSON object: '",
                                                   std::string(text.substr(0, 200)), "'"));
  }
  std::set<std::string> known(kFields.begin(), kFields.end());
  known.insert(kOptionalFields.begin(), kOptionalFields.end());
  std::vector<std::string> unknown, missing;
  for (const auto& [key, value] : object.items()) {
    if (!known.contains(key)) unknown.push_back(key);
  }
  for (const char* field : kFields) {
    if (!object.contains(field)) missing.emplace_back(field);
  }
  if (!unknown.empty() || !missing.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "model_config: unknown field(s) [", absl::StrJoin(unknown, ", "), "], missing field(s) [",
        absl::StrJoin(missing, ", "), "]; known fields: ", absl::StrJoin(known, ", ")));
  }
  ModelConfig c;
  auto assign_int = [&](std::string_view field, int* out) -> absl::Status {
    absl::StatusOr<int> v = PositiveInt(object, field);
    if (!v.ok()) return v.status();
    *out = *v;
    return absl::OkStatus();
  };
  absl::Status s;
  if (!(s = assign_int("num_parts", &c.num_parts)).ok()) return s;
  if (!(s = assign_int("in_features", &c.in_features)).ok()) return s;
  if (!(s = assign_int("encoder_local_width", &c.encoder_local_width)).ok()) return s;
  if (!(s = assign_int("encoder_global_width", &c.encoder_global_width)).ok()) return s;
  if (!(s = assign_int("part_code_width", &c.part_code_width)).ok()) return s;
  if (!(s = assign_int("proxy_face_budget", &c.proxy_face_budget)).ok()) return s;
  if (c.in_features != 6) {
    return FieldError("in_features",
                      absl::StrCat("must be 6 ([position, unit normal]), got ", c.in_features));
  }
  absl::StatusOr<std::vector<int>> trunk = PositiveInts(object, "trunk_widths");
  if (!trunk.ok()) return trunk.status();
  c.trunk_widths = *trunk;
  absl::StatusOr<std::vector<int>> predictor = PositiveInts(object, "predictor_widths");
  if (!predictor.ok()) return predictor.status();
  if (predictor->size() != 3) {
    return FieldError("predictor_widths",
                      absl::StrCat("must have 3 entries, got ", predictor->size()));
  }
  std::copy(predictor->begin(), predictor->end(), c.predictor_widths.begin());
  absl::StatusOr<std::vector<int>> decoder = PositiveInts(object, "decoder_widths");
  if (!decoder.ok()) return decoder.status();
  c.decoder_widths = *decoder;
  const json& residual = object.at("decoder_residual");
  if (!residual.is_boolean()) {
    return FieldError("decoder_residual",
                      absl::StrCat("must be true or false, got ", residual.dump()));
  }
  c.decoder_residual = residual.get<bool>();
  for (auto [field, out] :
       {std::pair{"bn_eps", &c.bn_eps}, std::pair{"bn_momentum", &c.bn_momentum},
        std::pair{"part_weight_eps", &c.part_weight_eps}}) {
    absl::StatusOr<double> v = NonNegativeNumber(object, field);
    if (!v.ok()) return v.status();
    *out = *v;
  }
  if (!(s = ParsePartTemplate(object, c)).ok()) return s;
  return c;
}

std::string ModelConfigToJson(const ModelConfig& c) {
  json object = {
      {"bn_eps", c.bn_eps},
      {"bn_momentum", c.bn_momentum},
      {"decoder_residual", c.decoder_residual},
      {"decoder_widths", c.decoder_widths},
      {"encoder_global_width", c.encoder_global_width},
      {"encoder_local_width", c.encoder_local_width},
      {"in_features", c.in_features},
      {"num_parts", c.num_parts},
      {"part_code_width", c.part_code_width},
      {"part_weight_eps", c.part_weight_eps},
      {"predictor_widths", c.predictor_widths},
      {"proxy_face_budget", c.proxy_face_budget},
      {"trunk_widths", c.trunk_widths},
  };
  if (!c.part_parents.empty()) object["part_parents"] = c.part_parents;
  if (!c.part_names.empty()) object["part_names"] = c.part_names;
  if (c.weight_smoothing_steps != 0) object["weight_smoothing_steps"] = c.weight_smoothing_steps;
  if (c.predictor_global_width != 0) object["predictor_global_width"] = c.predictor_global_width;
  return object.dump();
}

double EncoderFlops(const ModelConfig& config, double vertices, double edges) {
  const double n = vertices;
  double flops = 0;
  int c_in = config.in_features;
  for (int w : config.trunk_widths) {
    flops += 2 * (2 * n * c_in * w) + 2 * edges * w * w + 2 * n * w * w;
    c_in = w;
  }
  flops += 2 * n * config.trunk_out() * config.encoder_local_width;
  flops += 2 * n * config.num_parts * config.encoder_local_width;
  return flops;
}

}  // namespace rigless
