// The C++ tensor list against the Python one (training/rigless_train/tensor_names.py),
// for several configs: the two languages must never disagree on a weights file.
#include "core/model/tensor_names.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

// Python's expected_tensors(config) as [[name, shape], ...] in file order, or
// nullopt when /usr/bin/python3 cannot run it.
std::optional<nlohmann::json> PythonTensors(const ModelConfig& config) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path();
  const std::filesystem::path config_path = dir / ("rigless_names_cfg_" + std::to_string(getpid()));
  const std::filesystem::path out_path = dir / ("rigless_names_out_" + std::to_string(getpid()));
  std::ofstream(config_path) << ModelConfigToJson(config);
  const std::string command = "cd '" + (testing::RepoDir() / "training").string() +
                              "' && /usr/bin/python3 -c 'import json,sys\n"
                              "from rigless_train.config import ModelConfig\n"
                              "from rigless_train.tensor_names import expected_tensors\n"
                              "cfg = ModelConfig.from_json(open(sys.argv[1]).read())\n"
                              "json.dump([[n, list(s)] for n, s in expected_tensors(cfg).items()], "
                              "open(sys.argv[2], \"w\"))' '" +
                              config_path.string() + "' '" + out_path.string() + "'";
  const int rc = std::system(command.c_str());
  std::filesystem::remove(config_path);
  if (rc != 0) return std::nullopt;
  std::ifstream in(out_path);
  nlohmann::json out = nlohmann::json::parse(in);
  std::filesystem::remove(out_path);
  return out;
}

TEST(TensorNamesTest, MatchesPythonForSeveralConfigs) {
  ModelConfig paper;
  ModelConfig tiny;
  tiny.trunk_widths = {8, 16, 32};
  tiny.predictor_widths = {32, 32, 16};
  tiny.encoder_local_width = 32;
  tiny.encoder_global_width = 24;
  tiny.part_code_width = 16;
  tiny.decoder_widths = {32, 16};
  tiny.num_parts = 12;
  ModelConfig two_layers = paper;
  two_layers.trunk_widths = {32, 64};
  for (const ModelConfig& config : {paper, tiny, two_layers}) {
    std::optional<nlohmann::json> python = PythonTensors(config);
    if (!python) {
      if (testing::RunningUnderCi()) FAIL() << "/usr/bin/python3 could not list tensor names";
      GTEST_SKIP() << "/usr/bin/python3 with rigless_train not available";
    }
    const std::vector<TensorSpec> cpp = ExpectedTensors(config);
    ASSERT_EQ(cpp.size(), python->size()) << ModelConfigToJson(config);
    for (size_t i = 0; i < cpp.size(); ++i) {
      EXPECT_EQ(cpp[i].name, (*python)[i][0].get<std::string>()) << "entry " << i;
      EXPECT_EQ(cpp[i].shape, (*python)[i][1].get<std::vector<int64_t>>()) << cpp[i].name;
    }
  }
}

TEST(TensorNamesTest, PaperWidthsHaveTheDocumentedSize) {
  int64_t parameters = 0;
  const std::vector<TensorSpec> specs = ExpectedTensors(ModelConfig{});
  for (const TensorSpec& s : specs) {
    if (s.name.ends_with("running_mean") || s.name.ends_with("running_var")) continue;
    int64_t n = 1;
    for (int64_t d : s.shape) n *= d;
    parameters += n;
  }
  EXPECT_EQ(specs.size(), 154u);  // docs/weights-format.md
  EXPECT_EQ(parameters, 1'152'303);
}

}  // namespace
}  // namespace rigless
