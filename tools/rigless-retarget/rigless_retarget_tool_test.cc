// Runs rigless-retarget as the README's main job does, with the shipped default model.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "core/io/mesh_io.h"
#include "core/model/network.h"
#include "tests/testing/run_tool.h"
#include "tests/testing/shared_assets.h"

namespace {

namespace fs = std::filesystem;

rigless::testing::ToolResult RunRetarget(const std::string& args) {
  return rigless::testing::RunTool(RIGLESS_RETARGET_BIN, args);
}

fs::path DefaultModel() { return rigless::testing::RepoDir() / "models/default/model.safetensors"; }

TEST(RiglessRetargetToolTest, ShippedDefaultModelLoads) {
  absl::StatusOr<rigless::PoseTransferNetwork> network =
      rigless::PoseTransferNetwork::Load(DefaultModel());
  ASSERT_TRUE(network.ok()) << network.status();
  EXPECT_EQ(network->num_parts(), 40);
}

TEST(RiglessRetargetToolTest, UsageErrors) {
  rigless::testing::ToolResult help = RunRetarget("--help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.output.find("--target"), std::string::npos);
  rigless::testing::ToolResult missing = RunRetarget("--model x");
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.output.find("required"), std::string::npos) << missing.output;
  rigless::testing::ToolResult bad_model =
      RunRetarget("--model /nonexistent.safetensors --source a.glb --target b.obj --out /tmp/x");
  EXPECT_EQ(bad_model.exit_code, 1);
  EXPECT_NE(bad_model.output.find("/nonexistent.safetensors"), std::string::npos)
      << bad_model.output;
}

// The README demo: a human's clip onto a cartoon bison, frames in target order.
TEST(RiglessRetargetToolTest, RetargetsTheDemoClipOntoTheDemoCharacter) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path assets = *rigless::testing::SharedDir() / "assets/assimp-rigged-misc";
  const fs::path out =
      fs::temp_directory_path() / ("rigless_retarget_test_" + std::to_string(::getpid()));
  rigless::testing::ToolResult r =
      RunRetarget("--model " + DefaultModel().string() + " --source " +
                  (assets / "BCN_Epileptic.glb").string() + " --clip Epileptisch --target " +
                  (assets / "Testwuson.glb").string() + " --out " + out.string() + " --frames 3");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("transferred 3 frames"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(out / "sheet.png"));
  EXPECT_TRUE(fs::exists(out / "parts.png"));
  absl::StatusOr<rigless::Mesh> frame = rigless::ReadMesh(out / "frame_002.obj");
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->num_vertices(), 2124);  // Testwuson's welded rest mesh (docs/assets-loading.md)
  EXPECT_TRUE(frame->vertices.allFinite());

  rigless::testing::ToolResult bad_clip =
      RunRetarget("--model " + DefaultModel().string() + " --source " +
                  (assets / "BCN_Epileptic.glb").string() + " --clip Dance --target " +
                  (assets / "Testwuson.glb").string() + " --out " + out.string());
  EXPECT_EQ(bad_clip.exit_code, 1);
  EXPECT_NE(bad_clip.output.find("Epileptisch"), std::string::npos) << bad_clip.output;
  fs::remove_all(out);
}

}  // namespace
