// The `rigless` command line as users run it, against a server in a separate process
// (`rigless serve`), and in its in-process mode with the shipped default model: the
// README's main job, end to end.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>

#include "core/io/mesh_io.h"
#include "tests/testing/run_tool.h"
#include "tests/testing/shared_assets.h"

namespace {

namespace fs = std::filesystem;
using rigless::testing::ExitedWith;
using rigless::testing::RunTool;
using rigless::testing::ToolResult;

fs::path DefaultModel() { return rigless::testing::RepoDir() / "models/default/model.safetensors"; }
fs::path TinyModel() { return rigless::testing::RepoDir() / "models/tiny/model.safetensors"; }

fs::path TempDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir;
}

// A `rigless serve` child process on a free loopback port; stopped with SIGTERM.
class ServerProcess {
 public:
  explicit ServerProcess(const std::vector<std::string>& extra_flags) {
    log_ = TempDir("rigless_serve") / "server.log";
    pid_ = fork();
    if (pid_ == 0) {
      const int fd = ::open(log_.c_str(), O_CREAT | O_WRONLY | O_TRUNC, 0644);
      dup2(fd, STDERR_FILENO);
      std::vector<std::string> args = {RIGLESS_CLI_BIN,    "serve",       "--listen", "127.0.0.1:0",
                                       "--metrics-listen", "127.0.0.1:0", "--grace",  "5"};
      args.insert(args.end(), extra_flags.begin(), extra_flags.end());
      std::vector<char*> argv;
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    // The server logs {"event":"serving","port":N,...} once it listens.
    const std::regex serving("\"event\":\"serving\",\"port\":([0-9]+)");
    for (int i = 0; i < 300 && port_ == 0; ++i) {
      std::smatch match;
      const std::string text = Log();
      if (std::regex_search(text, match, serving)) port_ = std::stoi(match[1]);
      int status = 0;
      if (port_ == 0 && waitpid(pid_, &status, WNOHANG) == pid_) {
        exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
        pid_ = -1;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  ~ServerProcess() {
    if (pid_ > 0) Stop();
  }
  // SIGTERM, then the exit code (or -1 if it did not exit within 20 s: then SIGKILL).
  int Stop() {
    if (pid_ <= 0) return exit_code_;
    kill(pid_, SIGTERM);
    for (int i = 0; i < 400; ++i) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
        return exit_code_;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
    return -1;
  }
  int port() const { return port_; }
  int exit_code() const { return exit_code_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  std::string Log() const {
    std::ifstream in(log_);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }

 private:
  pid_t pid_ = -1;
  int port_ = 0;
  int exit_code_ = -1;
  fs::path log_;
};

ToolResult Rigless(const std::string& args) { return RunTool(RIGLESS_CLI_BIN, args); }

TEST(RiglessCliTest, UsageAndErrors) {
  EXPECT_EQ(Rigless("").exit_code, 2);
  EXPECT_TRUE(ExitedWith(Rigless("retarget --help"), 0, "--target"));
  EXPECT_TRUE(ExitedWith(Rigless("retarget --source a.glb"), 2, "--target is required"));
  EXPECT_TRUE(ExitedWith(Rigless("retarget --source a.glb --target b.obj --out c.glb --colour red"),
                         2, "--colour"));
  EXPECT_TRUE(ExitedWith(Rigless("serve --help"), 0, "RIGLESS_METRICS_LISTEN"));
}

TEST(RiglessCliTest, CorruptModelExitsNonZeroWithAClearError) {
  const fs::path dir = TempDir("rigless_corrupt_model");
  std::ofstream(dir / "bad.safetensors") << "garbage";
  ServerProcess server({"--model", (dir / "bad.safetensors").string()});
  EXPECT_EQ(server.port(), 0) << "a server with a corrupt model must never listen";
  EXPECT_EQ(server.exit_code(), 1);
  EXPECT_NE(server.Log().find("bad.safetensors"), std::string::npos) << server.Log();
  fs::remove_all(dir);
}

// A separate server process: health, a retarget through it, then a clean SIGTERM drain.
TEST(RiglessCliTest, SeparateProcessServerRetargetsAndDrains) {
  ServerProcess server({"--model", TinyModel().string(), "--threads", "2"});
  ASSERT_GT(server.port(), 0) << server.Log();
  EXPECT_TRUE(ExitedWith(Rigless("health --server " + server.address()), 0, "SERVING"));

  const fs::path dir = TempDir("rigless_cli_frames");
  // A two-frame OBJ sequence as the source motion (the sequence input of `retarget`).
  const fs::path frames = dir / "frames";
  fs::create_directories(frames);
  rigless::Mesh box;
  box.vertices.resize(8, 3);
  for (int i = 0; i < 8; ++i) {
    box.vertices.row(i) << float(i & 1), float((i >> 1) & 1) * 2, float((i >> 2) & 1) * 0.5f;
  }
  box.faces.resize(12, 3);
  box.faces << 0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4, 2, 6, 3, 3, 6, 7, 0, 4, 2, 2,
      4, 6, 1, 3, 5, 3, 7, 5;
  ASSERT_TRUE(rigless::WriteMesh(frames / "f0.obj", box).ok());
  rigless::Mesh moved = box;
  moved.vertices.col(0).array() += moved.vertices.col(1).array() * 0.2f;
  ASSERT_TRUE(rigless::WriteMesh(frames / "f1.obj", moved).ok());
  ASSERT_TRUE(rigless::WriteMesh(dir / "target.obj", box).ok());

  ToolResult r =
      Rigless("retarget --server " + server.address() + " --source " + frames.string() +
              " --target " + (dir / "target.obj").string() + " --out " + (dir / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.output << server.Log();
  EXPECT_NE(r.output.find("retargeted 2 frames"), std::string::npos) << r.output;
  absl::StatusOr<rigless::Mesh> result = rigless::ReadMesh(dir / "out/frame_0001.obj");
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->num_vertices(), 8);

  // The same through the transforms stream: the client poses the part transforms itself, and
  // the result is the vertex stream's within the two streams' error bounds (1e-4 of the
  // height each) and the OBJ files' printed precision.
  ToolResult by_transforms =
      Rigless("retarget --server " + server.address() + " --source " + frames.string() +
              " --target " + (dir / "target.obj").string() + " --out " + (dir / "out2").string() +
              " --wire part-transforms");
  ASSERT_EQ(by_transforms.exit_code, 0) << by_transforms.output << server.Log();
  EXPECT_NE(by_transforms.output.find("bytes/frame of part transforms down"), std::string::npos)
      << by_transforms.output;
  absl::StatusOr<rigless::Mesh> posed = rigless::ReadMesh(dir / "out2/frame_0001.obj");
  ASSERT_TRUE(posed.ok()) << posed.status();
  EXPECT_LT((posed->vertices - result->vertices).cwiseAbs().maxCoeff(), 2 * 2e-4f + 1e-5f);
  EXPECT_TRUE(ExitedWith(Rigless("retarget --server " + server.address() + " --source " +
                                 frames.string() + " --target t.obj --out o --wire bones"),
                         2, "--wire"));

  EXPECT_EQ(server.Stop(), 0) << server.Log();
  EXPECT_NE(server.Log().find("\"event\":\"stopped\""), std::string::npos);
  fs::remove_all(dir);
}

// The README's main job: a human's clip onto a cartoon bison with the shipped model, to a
// glTF with one morph target per frame and a contact sheet.
TEST(RiglessCliTest, RetargetsTheDemoClipWithTheDefaultModel) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path assets = *rigless::testing::SharedDir() / "assets/assimp-rigged-misc";
  const fs::path dir = TempDir("rigless_cli_demo");
  const std::string common = " --model " + DefaultModel().string() + " --source " +
                             (assets / "BCN_Epileptic.glb").string() + " --target " +
                             (assets / "Testwuson.glb").string();
  ToolResult r =
      Rigless("retarget" + common + " --clip Epileptisch --frames 4 --out " +
              (dir / "result.glb").string() + " --sheet " + (dir / "sheet.png").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("retargeted 4 frames"), std::string::npos) << r.output;
  EXPECT_GT(fs::file_size(dir / "sheet.png"), 1000u);

  // Skinned by default: the playback of the skin matches the vertex stream (the tool refuses
  // to write a skin that differs by more than 1e-3 of the height).
  EXPECT_NE(r.output.find("skinned playback vs the vertex stream: max"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("glTF document edit"), std::string::npos) << r.output;
  // Through the transforms stream the 8-influence skin takes the server's own part transforms:
  // its playback is off the posed stream only by the Draco quantisation of the rest mesh
  // (1.1e-4 of the height here; the fit from the vertex stream leaves 2.6e-4).
  ToolResult streamed = Rigless("retarget" + common + " --clip Epileptisch --frames 4 --out " +
                                (dir / "streamed.glb").string() + " --wire part-transforms");
  ASSERT_EQ(streamed.exit_code, 0) << streamed.output;
  const std::string playback = "skinned playback vs the vertex stream: max ";
  const size_t at = streamed.output.find(playback);
  ASSERT_NE(at, std::string::npos) << streamed.output;
  EXPECT_LT(std::stod(streamed.output.substr(at + playback.size())), 2e-4) << streamed.output;
  ToolResult morph = Rigless("retarget" + common + " --clip Epileptisch --frames 4 --out " +
                             (dir / "morph.glb").string() + " --output-mode morph");
  ASSERT_EQ(morph.exit_code, 0) << morph.output;
  EXPECT_GT(fs::file_size(dir / "morph.glb"), 4u * 2124 * 12);  // 4 morph targets of 2124 vertices

  ToolResult bad_clip =
      Rigless("retarget" + common + " --clip Dance --out " + (dir / "x").string());
  EXPECT_EQ(bad_clip.exit_code, 2);
  EXPECT_NE(bad_clip.output.find("Epileptisch"), std::string::npos) << bad_clip.output;

  ToolResult parts = Rigless("skinning " + (assets / "Testwuson.glb").string() + " --model " +
                             DefaultModel().string() + " --out " + (dir / "parts.ply").string());
  ASSERT_EQ(parts.exit_code, 0) << parts.output;
  absl::StatusOr<rigless::Mesh> ply = rigless::ReadMesh(dir / "parts.ply");
  ASSERT_TRUE(ply.ok()) << ply.status();
  EXPECT_EQ(ply->num_vertices(), 2124);
  fs::remove_all(dir);
}

// Output formats are checked before any work; a wrong one is a usage error (exit 2).
TEST(RiglessCliTest, UnknownOutputExtensionFailsBeforeWork) {
  const std::string args =
      " --source missing.glb --target missing.glb --model " + TinyModel().string();
  ToolResult usdz = Rigless("retarget" + args + " --out result.usdz");
  EXPECT_EQ(usdz.exit_code, 2);
  EXPECT_NE(usdz.output.find("unknown extension '.usdz'"), std::string::npos) << usdz.output;
  EXPECT_EQ(usdz.output.find("missing.glb"), std::string::npos) << "checked before reading";
  EXPECT_TRUE(ExitedWith(Rigless("retarget" + args + " --out result.fbx --output-mode morph"), 2,
                         "morph-target output is written as .glb only"));
  EXPECT_EQ(Rigless("retarget" + args + " --out r.glb --influences 3").exit_code, 2);
  ToolResult version = Rigless("--version");
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_EQ(version.output.rfind("rigless ", 0), 0u) << version.output;
  ToolResult help = Rigless("--help");
  EXPECT_NE(help.output.find("exit codes:"), std::string::npos) << help.output;
}

TEST(RiglessCliTest, InfoDescribesAFile) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path assets = *rigless::testing::SharedDir() / "assets";
  ToolResult knight = Rigless("info " + (assets / "kaykit-adventurers/Knight.glb").string());
  ASSERT_EQ(knight.exit_code, 0) << knight.output;
  for (const char* expected : {"meshes: 15 primitives", "'knight_texture'", "skeleton: 41 joints",
                               "clips: 76", "frames", "fps", "UV set"}) {
    EXPECT_NE(knight.output.find(expected), std::string::npos) << expected << "\n" << knight.output;
  }
  ToolResult bvh = Rigless("info " + (assets / "mocap-bvh/01_01.bvh").string());
  ASSERT_EQ(bvh.exit_code, 0) << bvh.output;
  EXPECT_NE(bvh.output.find("31 joints"), std::string::npos) << bvh.output;
  EXPECT_NE(bvh.output.find("2752 frames at 120"), std::string::npos) << bvh.output;
  EXPECT_EQ(Rigless("info /does/not/exist.glb").exit_code, 2);
}

// Issue 14's done-criterion: a BVH of ../shared drives Knight.glb, written as .glb and .fbx
// that keep all 15 primitives and their material.
TEST(RiglessCliTest, BvhSourceOntoKnightWritesGlbAndFbx) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path assets = *rigless::testing::SharedDir() / "assets";
  const fs::path dir = TempDir("rigless_cli_bvh");
  for (const char* name : {"knight_walk.glb", "knight_walk.fbx"}) {
    ToolResult r = Rigless("retarget --model " + DefaultModel().string() + " --source " +
                           (assets / "mocap-bvh/01_01.bvh").string() + " --frames 6 --target " +
                           (assets / "kaykit-adventurers/Knight.glb").string() + " --out " +
                           (dir / name).string() + " --sheet " + (dir / "sheet.png").string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_NE(r.output.find("01_01.bvh (31 joints, body of"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("6 skinned primitives, 9 pieces re-parented"), std::string::npos)
        << r.output;
    // Nothing dropped silently: the held props are named.
    EXPECT_NE(r.output.find("2H_Sword"), std::string::npos) << r.output;
    ToolResult info = Rigless("info " + (dir / name).string());
    ASSERT_EQ(info.exit_code, 0) << info.output;
    EXPECT_NE(info.output.find("meshes: 15 primitives"), std::string::npos) << info.output;
    EXPECT_NE(info.output.find("'knight_texture'"), std::string::npos) << info.output;
  }
  fs::remove_all(dir);
}

}  // namespace
