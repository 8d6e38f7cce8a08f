// Runs the rigless-render binary as a user would.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <utility>

#include "core/eval/manifest.h"
#include "stb_image.h"
#include "tests/testing/run_tool.h"
#include "tests/testing/shared_assets.h"

namespace {

namespace fs = std::filesystem;

using Result = rigless::testing::ToolResult;
using rigless::testing::ExitedWith;

Result RunTool(const std::string& args) {
  return rigless::testing::RunTool(RIGLESS_RENDER_BIN, args);
}

fs::path OutPath(const std::string& name) {
  return fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()) + ".png");
}

TEST(RiglessRenderToolTest, HelpAndUsageErrors) {
  EXPECT_TRUE(ExitedWith(RunTool("--help"), 0, "--manifest"));

  EXPECT_TRUE(ExitedWith(RunTool("a.obj"), 2, "--out"));

  EXPECT_TRUE(
      ExitedWith(RunTool("--out x.png --views front,left a.obj"), 2, "unknown view 'left'"));

  EXPECT_TRUE(ExitedWith(RunTool("--out " + OutPath("missing").string() + " /nonexistent/a.obj"), 1,
                         "/nonexistent/a.obj"));
}

TEST(RiglessRenderToolTest, RendersAnEvaluationCase) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path manifest = *rigless::testing::SharedDir() / "eval/dev/manifest.jsonl";
  absl::StatusOr<std::vector<rigless::EvalCase>> cases = rigless::ReadManifest(manifest);
  ASSERT_TRUE(cases.ok()) << cases.status();
  const std::string id = cases->front().id;
  const fs::path gt_mesh = cases->front().target_posed;
  const fs::path out = OutPath("rigless_render_case");
  // The ground truth doubles as the prediction: four columns, two view rows.
  Result r = RunTool("--out " + out.string() + " --size 128 --views front,side --manifest " +
                     manifest.string() + " --case '" + id + "' --prediction " + gt_mesh.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  int w = 0, h = 0, channels = 0;
  unsigned char* pixels = stbi_load(out.c_str(), &w, &h, &channels, 3);
  ASSERT_NE(pixels, nullptr) << out;
  // 4 tiles of 128 + 5 gaps of 4 wide; a title band plus 2 rows of 128 + 3 gaps high.
  EXPECT_EQ(w, 4 * 128 + 5 * 4);
  EXPECT_GT(h, 2 * 128 + 3 * 4);
  EXPECT_LT(h, 2 * 128 + 3 * 4 + 40);
  // Part colours are saturated; the default grey and the backgrounds are not.
  int saturated = 0;
  for (int i = 0; i < w * h; ++i) {
    const unsigned char* p = pixels + 3 * i;
    const int hi = std::max({p[0], p[1], p[2]}), lo = std::min({p[0], p[1], p[2]});
    saturated += hi - lo > 60;
  }
  EXPECT_GT(saturated, w * h / 50);
  stbi_image_free(pixels);
  fs::remove(out);

  EXPECT_TRUE(ExitedWith(RunTool("--out " + out.string() + " --manifest " + manifest.string() +
                                 " --case no/such/case"),
                         1, "no case 'no/such/case'"));
}

// Width and height of a PNG, or (0, 0) when it cannot be read.
std::pair<int, int> PngSize(const fs::path& path) {
  int w = 0, h = 0, channels = 0;
  if (stbi_info(path.c_str(), &w, &h, &channels) == 0) return {0, 0};
  return {w, h};
}

TEST(RiglessRenderToolTest, MeshesWithPartsSideBySide) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path dev = *rigless::testing::SharedDir() / "eval/dev";
  const fs::path out = OutPath("rigless_render_meshes");
  const std::string knight = (dev / "meshes/kaykit__Knight.obj").string();
  Result r =
      RunTool("--out " + out.string() + " --size 100 --views front,side,3q " + knight +
              ":knight --parts " + knight + "=" + (dev / "parts/kaykit__Knight.txt").string() +
              " " + (dev / "meshes/kaykit__Mage.obj").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(PngSize(out), std::make_pair(2 * 100 + 3 * 4, 3 * 100 + 4 * 4));
  fs::remove(out);

  // A parts file of another character has the wrong number of lines.
  Result wrong = RunTool("--out " + out.string() + " " + knight + " --parts " + knight + "=" +
                         (dev / "parts/quaternius__Horse.txt").string());
  EXPECT_EQ(wrong.exit_code, 1);
  EXPECT_NE(wrong.output.find("parts for " + knight), std::string::npos) << wrong.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(RiglessRenderToolTest, ClipFrameStrip) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path glb =
      *rigless::testing::SharedDir() / "assets/kenney-mini-characters/character-male-a.glb";
  const fs::path out = OutPath("rigless_render_strip");
  Result r = RunTool("--out " + out.string() + " --size 64 --character " + glb.string() +
                     " --clip walk --frames 5");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(PngSize(out).first, 5 * 64 + 6 * 4);
  fs::remove(out);

  Result unknown =
      RunTool("--out " + out.string() + " --character " + glb.string() + " --clip moonwalk");
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_NE(unknown.output.find("no clip 'moonwalk'"), std::string::npos) << unknown.output;
  EXPECT_NE(unknown.output.find("walk"), std::string::npos);
}

}  // namespace
