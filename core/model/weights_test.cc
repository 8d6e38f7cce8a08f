#include "core/model/weights.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/model/tensor_names.h"
#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

using nlohmann::json;
using ::testing::AllOf;
using ::testing::HasSubstr;

std::filesystem::path TinyModel() {
  return testing::RepoDir() / "models" / "tiny" / "model.safetensors";
}

std::string ReadBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return std::move(s).str();
}

// The tiny model split into its header and data section, reassembled after edits.
struct Container {
  json header;
  std::string data;

  static Container Of(const std::string& bytes) {
    uint64_t length = 0;
    std::memcpy(&length, bytes.data(), 8);
    return {json::parse(bytes.substr(8, length)), bytes.substr(8 + length)};
  }
  std::string Bytes() const {
    const std::string text = header.dump();
    const uint64_t length = text.size();
    std::string out(8, '\0');
    std::memcpy(out.data(), &length, 8);
    return out + text + data;
  }
};

absl::StatusOr<ModelWeights> Parse(std::string bytes) {
  absl::StatusOr<SafetensorsFile> file =
      SafetensorsFile::Parse(std::move(bytes), "test.safetensors");
  if (!file.ok()) return file.status();
  return ValidateWeights(*std::move(file));
}

TEST(WeightsTest, LoadsTheTinyModelWithItsConfig) {
  absl::StatusOr<ModelWeights> w = LoadWeights(TinyModel());
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_EQ(w->config.num_parts, 40);
  EXPECT_EQ(w->config.trunk_widths, (std::vector<int>{8, 16, 32}));
  EXPECT_EQ(w->file.tensors().size(), ExpectedTensors(w->config).size());
  absl::StatusOr<RowMatrixXf> t = w->Tensor("predictor.trunk.gcu0.edge.lin0.weight");
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(t->rows(), 8);
  EXPECT_EQ(t->cols(), 12);
}

TEST(WeightsTest, ParseWeightsFromBytesMatchesLoadWeights) {
  absl::StatusOr<ModelWeights> from_file = LoadWeights(TinyModel());
  absl::StatusOr<ModelWeights> from_bytes = ParseWeights(ReadBytes(TinyModel()), "tiny bytes");
  ASSERT_TRUE(from_file.ok()) << from_file.status();
  ASSERT_TRUE(from_bytes.ok()) << from_bytes.status();
  EXPECT_EQ(from_bytes->config.num_parts, from_file->config.num_parts);
  EXPECT_EQ(from_bytes->file.tensors().size(), from_file->file.tensors().size());
  absl::StatusOr<ModelWeights> bad = ParseWeights("not a weights file", "tiny bytes");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("tiny bytes"), std::string::npos) << bad.status();
}

TEST(WeightsTest, MissingFileIsNotFound) {
  EXPECT_EQ(LoadWeights("/nonexistent/w.safetensors").status().code(), absl::StatusCode::kNotFound);
}

TEST(WeightsTest, RejectsTruncatedAndCorruptContainers) {
  const std::string good = ReadBytes(TinyModel());
  ASSERT_TRUE(Parse(good).ok());
  EXPECT_THAT(Parse(good.substr(0, 5)).status().message(), HasSubstr("shorter than the 8-byte"));
  EXPECT_THAT(Parse(good.substr(0, good.size() - 4)).status().message(),
              HasSubstr("outside the data section"));
  uint64_t length = 0;
  std::memcpy(&length, good.data(), 8);
  EXPECT_THAT(Parse(good.substr(0, 8 + length / 2)).status().message(),
              HasSubstr("exceeds the file"));
  std::string huge = good;
  const uint64_t big = uint64_t{1} << 40;
  std::memcpy(huge.data(), &big, 8);
  EXPECT_THAT(Parse(huge).status().message(), HasSubstr("exceeds the file"));
  std::string garbage = good;
  garbage[8] = '[';
  garbage[9] = '#';
  EXPECT_THAT(Parse(garbage).status().message(), HasSubstr("not valid UTF-8 JSON"));
  EXPECT_THAT(Parse(good + "xxxx").status().message(), HasSubstr("trailing bytes"));
}

TEST(WeightsTest, RejectsBadTensorEntries) {
  const Container good = Container::Of(ReadBytes(TinyModel()));
  const std::string name = "encoder.part.lin0.bias";
  {
    Container c = good;
    c.header[name]["dtype"] = "Q8";
    EXPECT_THAT(Parse(c.Bytes()).status().message(), HasSubstr("unknown dtype"));
  }
  {
    Container c = good;
    c.header[name]["shape"] = json::array({-16});
    EXPECT_THAT(Parse(c.Bytes()).status().message(), HasSubstr("non-negative integer"));
  }
  {
    Container c = good;
    c.header[name]["extra"] = 1;
    EXPECT_THAT(Parse(c.Bytes()).status().message(), HasSubstr("exactly dtype, shape"));
  }
  {
    // Two tensors claiming the same bytes: overlap (and a gap elsewhere).
    Container c = good;
    c.header[name]["data_offsets"] = c.header["encoder.part.lin0.weight"]["data_offsets"];
    c.header[name]["shape"] = c.header["encoder.part.lin0.weight"]["shape"];
    EXPECT_THAT(Parse(c.Bytes()).status().message(), HasSubstr("overlaps"));
  }
  {
    Container c = good;
    c.header["__metadata__"]["format_version"] = 1;
    EXPECT_THAT(Parse(c.Bytes()).status().message(), HasSubstr("not a string"));
  }
}

TEST(WeightsTest, RejectsWrongMetadataNamingBothVersions) {
  const Container good = Container::Of(ReadBytes(TinyModel()));
  {
    Container c = good;
    c.header["__metadata__"]["format_version"] = "7";
    EXPECT_THAT(Parse(c.Bytes()).status().message(),
                AllOf(HasSubstr("format_version '7'"), HasSubstr("format_version '1'")));
  }
  {
    Container c = good;
    c.header["__metadata__"]["format"] = "rigless-golden";
    EXPECT_THAT(Parse(c.Bytes()).status().message(), HasSubstr("'format' is 'rigless-golden'"));
  }
  {
    Container c = good;
    c.header["__metadata__"]["architecture"] = "other";
    EXPECT_THAT(Parse(c.Bytes()).status().message(), HasSubstr("architecture"));
  }
  {
    Container c = good;
    json config = json::parse(c.header["__metadata__"]["model_config"].get<std::string>());
    config["dropout"] = 0.1;
    config.erase("bn_eps");
    c.header["__metadata__"]["model_config"] = config.dump();
    EXPECT_THAT(Parse(c.Bytes()).status().message(), AllOf(HasSubstr("unknown field(s) [dropout]"),
                                                           HasSubstr("missing field(s) [bn_eps]")));
  }
}

TEST(WeightsTest, RejectsMissingUnknownAndWronglyShapedTensors) {
  const Container good = Container::Of(ReadBytes(TinyModel()));
  {
    // Renaming keeps the container valid: one tensor missing, one unknown.
    Container c = good;
    c.header["decoder.lin9.bias"] = c.header["decoder.lin3.bias"];
    c.header.erase("decoder.lin3.bias");
    EXPECT_THAT(Parse(c.Bytes()).status().message(),
                AllOf(HasSubstr("1 missing tensor(s) [decoder.lin3.bias]"),
                      HasSubstr("1 unknown tensor(s) [decoder.lin9.bias]")));
  }
  {
    // Same byte count, transposed shape.
    Container c = good;
    c.header["decoder.lin3.weight"]["shape"] = json::array({16, 7});
    EXPECT_THAT(Parse(c.Bytes()).status().message(),
                HasSubstr("tensor 'decoder.lin3.weight' is F32 [16, 7], expected F32 [7, 16]"));
  }
}

TEST(ModelConfigTest, RoundTripsThroughJson) {
  ModelConfig c;
  c.trunk_widths = {4, 8};
  c.decoder_residual = false;
  absl::StatusOr<ModelConfig> back = ParseModelConfig(ModelConfigToJson(c));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, c);
  EXPECT_FALSE(ParseModelConfig("[1]").ok());
  json bad = json::parse(ModelConfigToJson(c));
  bad["num_parts"] = 0;
  EXPECT_THAT(ParseModelConfig(bad.dump()).status().message(), HasSubstr("num_parts"));
}

TEST(ModelConfigTest, PartTemplateIsOptionalAndChecked) {
  ModelConfig c;
  c.num_parts = 3;
  c.part_parents = {-1, 0, 1};
  c.part_names = {"pelvis", "spine", "head"};
  c.weight_smoothing_steps = 4;
  c.predictor_global_width = 16;
  absl::StatusOr<ModelConfig> back = ParseModelConfig(ModelConfigToJson(c));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, c);
  // A file written before the template existed has none: no fallback, no smoothing.
  json old = json::parse(ModelConfigToJson(c));
  old.erase("part_parents");
  old.erase("part_names");
  old.erase("weight_smoothing_steps");
  back = ParseModelConfig(old.dump());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(back->part_parents.empty());
  EXPECT_EQ(back->weight_smoothing_steps, 0);
  json bad = json::parse(ModelConfigToJson(c));
  bad["part_parents"] = {-1, 2, 1};  // 1 -> 2 -> 1
  EXPECT_THAT(ParseModelConfig(bad.dump()).status().message(), HasSubstr("cycle"));
  bad["part_parents"] = {-1, 0};
  EXPECT_THAT(ParseModelConfig(bad.dump()).status().message(), HasSubstr("2 entries"));
  bad = json::parse(ModelConfigToJson(c));
  bad["part_names"] = {"a"};
  EXPECT_THAT(ParseModelConfig(bad.dump()).status().message(), HasSubstr("part_names"));
  bad = json::parse(ModelConfigToJson(c));
  bad["weight_smoothing_steps"] = -1;
  EXPECT_THAT(ParseModelConfig(bad.dump()).status().message(), HasSubstr("weight_smoothing_steps"));
}

}  // namespace
}  // namespace rigless
