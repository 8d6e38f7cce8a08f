// rigless: the command line of the service.
//
//   rigless retarget --source walk.glb [--clip NAME] --target mesh.obj --out result.glb
//   rigless skinning MESH --out parts.png|parts.ply
//   rigless serve [server flags]          (the server; same flags as rigless-server)
//   rigless health --server ADDR          (exit 0 iff SERVING: container health checks)
//   rigless info --server ADDR            (model and limits of a server)
//   rigless info FILE                     (meshes, materials, skeleton, clips of a file)
//   rigless --version
//
// The command line is CLI11's (cli/cli.h: exit codes, --help, --version); each command's
// flags fill a struct below, and the command runs on that struct.
//
// retarget and skinning talk to --server ADDR, or without it to an in-process server on
// a loopback port with the shipped model, so the same code path is exercised either way.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "cli/cli.h"
#include "client/client.h"
#include "core/base/status_macros.h"
#include "core/base/version.h"
#include "core/io/asset_info.h"
#include "core/io/bvh.h"
#include "core/io/bvh_body.h"
#include "core/io/character.h"
#include "core/io/gltf_writer.h"
#include "core/io/mesh_io.h"
#include "core/io/skinned_export.h"
#include "core/render/contact_sheet.h"
#include "core/render/palette.h"
#include "core/skinning/lbs_fit.h"
#include "nlohmann/json.hpp"
#include "server/log.h"
#include "server/run.h"
#include "server/server.h"
#include "tools/rigless/common.h"

namespace rigless::tool {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// A progress bar on a terminal (redrawn at most every 100 ms); on a pipe or log file, a
// line every 10 % so logs stay readable.
class Progress {
 public:
  explicit Progress(size_t total) : total_(total), tty_(isatty(fileno(stderr)) != 0) {}
  void Update(size_t done) {
    const double seconds = std::chrono::duration<double>(Clock::now() - start_).count();
    const double rate = seconds > 0 ? done / seconds : 0.0;
    if (tty_) {
      if (done != total_ && seconds - last_draw_ < 0.1) return;
      last_draw_ = seconds;
      constexpr size_t kWidth = 30;
      const size_t filled = total_ == 0 ? kWidth : kWidth * done / total_;
      std::fprintf(stderr, "\r[%s%s] %zu/%zu frames  %.1f frames/s",
                   std::string(filled, '#').c_str(), std::string(kWidth - filled, ' ').c_str(),
                   done, total_, rate);
      if (done == total_) std::fprintf(stderr, "\n");
    } else if (done == total_ || done * 10 / total_ != (done - 1) * 10 / total_) {
      std::fprintf(stderr, "%zu/%zu frames, %.1f frames/s\n", done, total_, rate);
    }
  }

 private:
  const size_t total_;
  const bool tty_;
  const Clock::time_point start_ = Clock::now();
  double last_draw_ = -1;
};

absl::Status WriteSheet(const std::string& path, const SourceMotion& source, const Mesh& target,
                        const std::vector<Vertices>& results, const std::string& title) {
  const int frames = static_cast<int>(results.size());
  const int shown = std::min(frames, 8);
  std::vector<Mesh> source_meshes, result_meshes;
  for (int k = 0; k < shown; ++k) {
    const int f = shown == 1 ? 0 : k * (frames - 1) / (shown - 1);
    source_meshes.push_back(Mesh{source.frames[f], source.rest.faces});
    result_meshes.push_back(Mesh{results[f], target.faces});
  }
  std::vector<std::vector<render::SheetTile>> rows(2);
  for (int k = 0; k < shown; ++k) {
    const int f = shown == 1 ? 0 : k * (frames - 1) / (shown - 1);
    rows[0].push_back({&source_meshes[k], {}, render::View::kFront, absl::StrCat("source ", f), 0});
    rows[1].push_back({&result_meshes[k], {}, render::View::kFront, absl::StrCat("result ", f), 1});
  }
  render::ContactSheetOptions options;
  options.tile_width = options.tile_height = 256;
  options.title = title;
  RIGLESS_ASSIGN_OR_RETURN(render::Image sheet, render::RenderContactSheet(rows, options));
  return render::WritePng(sheet, path);
}

struct RetargetFlags {
  SourceFlags source;
  std::string target;
  std::string out;
  std::string sheet;
  std::string output_mode = "skinned";
  int influences = 8;
  bool analytic = false;
  int refine = 0;
  float smoothing = 0;
  std::string wire = "vertices";
  ConnectionFlags connection;
};

v1::TransferOptions TransferOptionsOf(const RetargetFlags& flags) {
  v1::TransferOptions options;
  options.set_analytic(flags.analytic);
  options.set_refine_iterations(static_cast<uint32_t>(flags.refine));
  options.set_temporal_smoothing(flags.smoothing);
  options.set_output(flags.wire == "part-transforms" ? v1::FRAME_OUTPUT_PART_TRANSFORMS
                                                     : v1::FRAME_OUTPUT_VERTICES);
  return options;
}

// What --out asks for, decided before any work.
struct OutputPlan {
  enum class Kind { kSkinned, kMorph, kObjFolder } kind = Kind::kSkinned;
  std::string path;
  int influences = 8;
};

// --output-mode and --influences are checked by CLI11 already.
absl::StatusOr<OutputPlan> PlanOutput(const RetargetFlags& flags) {
  OutputPlan plan;
  plan.path = flags.out;
  plan.influences = flags.influences;
  const std::string& mode = flags.output_mode;
  const fs::path out(plan.path);
  const std::string ext = absl::AsciiStrToLower(out.extension().string());
  std::error_code error;
  if (ext.empty() || fs::is_directory(out, error) || plan.path.back() == '/') {
    plan.kind = OutputPlan::Kind::kObjFolder;
    return plan;
  }
  if (mode == "morph") {
    if (ext != ".glb") {
      return absl::InvalidArgumentError(
          absl::StrCat("--out ", plan.path,
                       ": morph-target output is written as .glb only (or a folder of "
                       "OBJ frames); '",
                       ext, "' needs --output-mode skinned"));
    }
    plan.kind = OutputPlan::Kind::kMorph;
    return plan;
  }
  if (!IsSkinnedOutputExtension(ext)) {
    return absl::InvalidArgumentError(absl::StrCat("--out ", plan.path, ": unknown extension '",
                                                   ext, "'; write ", kSkinnedOutputExtensions,
                                                   " or a folder of OBJ frames (DIR/)"));
  }
  const fs::path folder = out.parent_path().empty() ? fs::path(".") : out.parent_path();
  if (!fs::is_directory(folder, error)) {
    return absl::InvalidArgumentError("--out " + plan.path + ": folder " + folder.string() +
                                      " does not exist");
  }
  return plan;
}

// The target: its rest mesh and, for a character file, what the loader kept and dropped.
struct TargetAsset {
  fs::path path;
  Mesh rest;
  std::optional<Character> character;  // absent for a plain mesh
  std::vector<MeshSource> sources;
};

absl::StatusOr<TargetAsset> LoadTarget(const fs::path& path) {
  TargetAsset target;
  target.path = path;
  if (IsMeshFile(path)) {
    RIGLESS_ASSIGN_OR_RETURN(target.rest, ReadMesh(path));
    target.sources = SourcesForPlainMesh(target.rest, path.stem().string());
    return target;
  }
  RIGLESS_ASSIGN_OR_RETURN(Character character, LoadCharacter(path));
  target.rest = character.rest;
  target.sources = character.sources;
  target.character = std::move(character);
  return target;
}

// The part names of the server's model (ModelConfig::part_names), or empty.
std::vector<std::string> PartNames(Client& client) {
  absl::StatusOr<v1::ModelInfo> info = client.ModelInfo();
  if (!info.ok()) return {};
  const nlohmann::json config =
      nlohmann::json::parse(info->model_config_json(), nullptr, /*allow_exceptions=*/false);
  std::vector<std::string> names;
  if (config.is_object() && config.contains("part_names") && config["part_names"].is_array()) {
    for (const auto& name : config["part_names"]) {
      names.push_back(name.is_string() ? name.get<std::string>() : std::string());
    }
  }
  return names;
}

// The skin of the target that reproduces `results`: the server's top-k weights (GetSkinning)
// and, until part transforms travel on the wire, the transforms recovered from the vertex
// stream (core/skinning/lbs_fit.h). Prints how closely 8 and 4 influences reproduce it.
// The part motion a transforms stream delivered (`--wire part-transforms`): the target's
// skin and every frame's K part transforms, in its normalised frame.
struct StreamedMotion {
  std::optional<wire::TargetSkin> skin;
  std::vector<PartTransforms> frames;
};

// The server's top-k weights of the target: from the transforms stream's skin when there was
// one, else from GetSkinning.
absl::StatusOr<SparseWeights> TargetWeights(const TargetAsset& target, const MeshRef& target_ref,
                                            const StreamedMotion* motion, Client& client) {
  if (motion != nullptr) return motion->skin->weights;
  RIGLESS_ASSIGN_OR_RETURN(v1::GetSkinningResponse skinning, client.Skinning(target_ref));
  const int n = target.rest.num_vertices();
  const int top_k = static_cast<int>(skinning.top_k());
  if (static_cast<int>(skinning.vertex_count()) != n || top_k < 1 ||
      skinning.part_ids_size() != n * top_k || skinning.weights_size() != n * top_k) {
    return absl::InternalError(absl::StrCat("the server's skinning of ", target.path.string(),
                                            " has ", skinning.vertex_count(), " vertices x ", top_k,
                                            " influences; the target has ", n));
  }
  SparseWeights weights;
  weights.num_parts = static_cast<int>(skinning.num_parts());
  weights.parts.resize(n, top_k);
  weights.weights.resize(n, top_k);
  for (int i = 0; i < n * top_k; ++i) {
    weights.parts.data()[i] = static_cast<int32_t>(skinning.part_ids(i));
    weights.weights.data()[i] = skinning.weights(i);
  }
  return weights;
}

// `motion`: the streamed part transforms, or null (a vertex stream): then the transforms are
// fitted to the results.
absl::Status WriteSkinned(const RetargetFlags& flags, const OutputPlan& plan,
                          const TargetAsset& target, const MeshRef& target_ref,
                          const std::vector<Vertices>& results, const StreamedMotion* motion,
                          double fps, Client& client) {
  RIGLESS_ASSIGN_OR_RETURN(const SparseWeights weights,
                           TargetWeights(target, target_ref, motion, client));
  const int top_k = weights.influences();
  std::vector<std::string> taken;
  if (target.character) taken = target.character->skeleton.joint_names;
  for (const MeshSource& s : target.sources) taken.push_back(s.node_name);
  const std::vector<std::string> names = PartNames(client);
  const Character* character = target.character ? &*target.character : nullptr;
  const float height =
      target.rest.vertices.col(1).maxCoeff() - target.rest.vertices.col(1).minCoeff();
  // The difference to the vertex stream with 8 and with 4 influences.
  double error[2] = {0, 0};
  int error_frame[2] = {0, 0}, error_vertex[2] = {0, 0};
  PartSkin written;
  for (int pass = 0; pass < 2; ++pass) {
    // Each skin's transforms are fitted with its own (renormalised) weights: the best skin
    // of that many influences, not the 8-influence transforms with weights cut off. A skin
    // with all the server's influences takes the streamed transforms as they are, when there
    // are streamed transforms.
    const int influences = std::min(pass == 0 ? 8 : 4, top_k);
    RIGLESS_ASSIGN_OR_RETURN(const SparseWeights kept, KeepTopInfluences(weights, influences));
    RIGLESS_ASSIGN_OR_RETURN(const PartCentres centres,
                             PartWeightedCentres(target.rest.vertices, kept));
    std::vector<PartTransforms> transforms;
    if (motion != nullptr && influences == top_k) {
      for (const PartTransforms& t : motion->frames) {
        transforms.push_back(motion->skin->InAssetUnits(t, centres));
      }
    } else {
      RIGLESS_ASSIGN_OR_RETURN(std::unique_ptr<LbsFitter> fitter,
                               LbsFitter::Create(target.rest.vertices, kept, centres));
      for (size_t f = 0; f < results.size(); ++f) {
        RIGLESS_ASSIGN_OR_RETURN(
            PartTransforms t,
            fitter->Fit(results[f], transforms.empty() ? nullptr : &transforms.back()));
        transforms.push_back(std::move(t));
      }
    }
    RIGLESS_ASSIGN_OR_RETURN(PartSkin skin,
                             BuildPartSkin(target.rest, character, kept, centres, transforms, names,
                                           taken, fps, influences));
    for (size_t f = 0; f < results.size(); ++f) {
      const Vertices played = PlayPartSkin(target.rest, skin, static_cast<int>(f));
      Eigen::Index vertex = 0;
      const double e = (played - results[f]).rowwise().norm().maxCoeff(&vertex) / height;
      if (e > error[pass]) {
        error[pass] = e;
        error_frame[pass] = static_cast<int>(f);
        error_vertex[pass] = static_cast<int>(vertex);
      }
    }
    if (influences == plan.influences || (pass == 0 && plan.influences > top_k)) {
      written = std::move(skin);
    }
  }
  std::fprintf(stderr,
               "skinned playback vs the vertex stream: max %.2g of the height with 8 influences "
               "(frame %d, vertex %d), %.2g with 4 (frame %d, vertex %d)\n",
               error[0], error_frame[0], error_vertex[0], error[1], error_frame[1],
               error_vertex[1]);
  // Anything that is not LBS of rigid part transforms (a per-vertex correction) cannot be
  // carried by a skin: refuse rather than write something else than what was computed.
  constexpr double kMaxSkinError = 1e-3;
  if (error[0] > kMaxSkinError) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the result is not linear blend skinning of rigid part transforms (frame ", error_frame[0],
        ", vertex ", error_vertex[0], " is ", error[0], " of the height away from any skin, limit ",
        kMaxSkinError,
        "): skinned output cannot carry it; use --output-mode morph or an OBJ folder"));
  }
  const bool streamed = motion != nullptr && written.influences == top_k;
  written.note = absl::StrCat(
      "rigless ", kVersion, ": motion of ", flags.source.source, " retargeted; part transforms ",
      streamed ? "as the server streamed them" : "recovered from the vertex stream",
      ", max difference ", error[written.influences == 8 ? 0 : 1], " of the height");
  SkinnedWriteReport report;
  RIGLESS_RETURN_IF_ERROR(WriteSkinnedAsset(target.path, target.sources,
                                            target.character ? nullptr : &target.rest, character,
                                            written, plan.path, &report));
  for (const std::string& note : report.notes) std::fprintf(stderr, "note: %s\n", note.c_str());
  std::error_code size_error;
  const auto bytes = fs::file_size(plan.path, size_error);
  std::printf(
      "wrote %s (%s): %d skinned primitives, %d pieces re-parented to part joints, %d static; "
      "%d joints x %zu frames (%d bytes of animation per frame), %.1f KB\n",
      plan.path.c_str(), report.writer.c_str(), report.skinned_primitives, report.reparented_nodes,
      report.static_primitives, written.num_joints(), results.size(), 28 * written.num_joints() + 4,
      size_error ? 0.0 : bytes / 1e3);
  return absl::OkStatus();
}

absl::Status Retarget(const RetargetFlags& flags) {
  RIGLESS_ASSIGN_OR_RETURN(const OutputPlan plan, PlanOutput(flags));
  const v1::TransferOptions options = TransferOptionsOf(flags);
  RIGLESS_ASSIGN_OR_RETURN(SourceMotion source, LoadSource(flags.source));
  RIGLESS_ASSIGN_OR_RETURN(TargetAsset target_asset, LoadTarget(flags.target));
  const Mesh& target = target_asset.rest;
  if (target_asset.character) {
    for (const std::string& dropped : target_asset.character->report.dropped_meshes) {
      std::fprintf(stderr, "note: %s: not given to the network: %s%s\n", flags.target.c_str(),
                   dropped.c_str(),
                   plan.kind == OutputPlan::Kind::kSkinned
                       ? "; in the output it follows the part of its bone"
                       : "; left out of this output (skinned output keeps it)");
    }
  }
  RIGLESS_ASSIGN_OR_RETURN(Connection connection, Connect(flags.connection));

  RIGLESS_ASSIGN_OR_RETURN(MeshRef source_ref,
                           Client::EncodeMesh(source.rest, flags.source.source));
  RIGLESS_ASSIGN_OR_RETURN(MeshRef target_ref, Client::EncodeMesh(target, flags.target));
  const Clock::time_point upload_start = Clock::now();
  RIGLESS_ASSIGN_OR_RETURN(
      int uploaded, connection.client->EnsureMeshes({&source_ref, &target_ref}, target_ref.id));
  std::fprintf(stderr,
               "%s: %d of 2 meshes uploaded (%zu + %zu Draco bytes) and prepared in %.2f s\n",
               connection.local ? "in-process server" : flags.connection.server.c_str(), uploaded,
               source_ref.draco.size(), target_ref.draco.size(),
               std::chrono::duration<double>(Clock::now() - upload_start).count());

  std::vector<Vertices> results(source.frames.size());
  Progress progress(results.size());
  const Clock::time_point start = Clock::now();
  StreamStats stats;
  const FrameSource frames{source.frames.size(), [&](uint64_t i) -> absl::StatusOr<Vertices> {
                             return source.frames[i];
                           }};
  // A transforms stream keeps the part motion as well (for the skin) and poses it here.
  std::optional<StreamedMotion> motion;
  if (options.output() == v1::FRAME_OUTPUT_PART_TRANSFORMS) {
    motion.emplace();
    motion->frames.resize(results.size());
    RIGLESS_RETURN_IF_ERROR(connection.client->StreamPartMotion(
        source_ref, target_ref, frames, options,
        [&](uint64_t i, const wire::TargetSkin& skin, PartTransforms t) -> absl::Status {
          if (!motion->skin.has_value()) motion->skin = skin;
          RIGLESS_ASSIGN_OR_RETURN(results[i], skin.Pose(t));
          motion->frames[i] = std::move(t);
          progress.Update(i + 1);
          return absl::OkStatus();
        },
        &stats));
  } else {
    RIGLESS_RETURN_IF_ERROR(connection.client->Stream(
        source_ref, target_ref, frames, options,
        [&](uint64_t i, Vertices v) {
          results[i] = std::move(v);
          progress.Update(i + 1);
          return absl::OkStatus();
        },
        &stats));
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  const double vertices = static_cast<double>(results.size()) * target.num_vertices();
  // The upload line above was written before the stream; a resume on a replica without the
  // meshes uploads them again, and the summary says so.
  std::string resumed;
  if (stats.resumes > 0) {
    resumed = absl::StrCat(" (", stats.resumes, stats.resumes == 1 ? " resume" : " resumes");
    if (stats.reuploads > 0) {
      absl::StrAppend(&resumed, "; ", stats.reuploads, stats.reuploads == 1 ? " mesh" : " meshes",
                      " uploaded again");
    }
    absl::StrAppend(&resumed, ")");
  }
  // Down: vertices per vertex and frame; part transforms per frame, the skin once per call.
  const std::string down =
      stats.skin_bytes > 0
          ? absl::StrFormat("%.0f bytes/frame of part transforms down (skin %.1f KB once)",
                            static_cast<double>(stats.bytes_received) / results.size(),
                            stats.skin_bytes / 1e3)
          : absl::StrFormat("%.2f bytes/vertex/frame down", stats.bytes_received / vertices);
  std::printf(
      "retargeted %zu frames of %s onto %s in %.2f s (%.1f ms/frame, %.1f frames/s); wire: "
      "%s, %.2f bytes/vertex/frame up%s\n",
      results.size(), source.description.c_str(), fs::path(flags.target).filename().c_str(),
      seconds, 1e3 * seconds / results.size(), results.size() / seconds, down.c_str(),
      stats.bytes_sent / (static_cast<double>(results.size()) * source.rest.num_vertices()),
      resumed.c_str());

  const std::string out = plan.path;
  if (plan.kind == OutputPlan::Kind::kSkinned) {
    RIGLESS_RETURN_IF_ERROR(WriteSkinned(flags, plan, target_asset, target_ref, results,
                                         motion.has_value() ? &*motion : nullptr, source.fps,
                                         *connection.client));
  } else if (plan.kind == OutputPlan::Kind::kMorph) {
    AnimatedMeshOptions glb;
    glb.name = fs::path(flags.target).stem().string();
    glb.frames_per_second = source.fps;
    RIGLESS_RETURN_IF_ERROR(WriteAnimatedGlb(out, target, results, glb));
    std::error_code size_error;
    const auto bytes = fs::file_size(out, size_error);
    std::printf("wrote %s (%zu frames as morph targets), %.1f KB\n", out.c_str(), results.size(),
                size_error ? 0.0 : bytes / 1e3);
  } else {
    std::error_code error;
    fs::create_directories(out, error);
    if (error) return absl::InvalidArgumentError("cannot create folder " + out);
    for (size_t i = 0; i < results.size(); ++i) {
      RIGLESS_RETURN_IF_ERROR(WriteMesh(fs::path(out) / absl::StrFormat("frame_%04d.obj", i),
                                        Mesh{results[i], target.faces}));
    }
    std::printf("wrote %zu OBJ frames to %s\n", results.size(), out.c_str());
  }
  if (!flags.sheet.empty()) {
    RIGLESS_RETURN_IF_ERROR(WriteSheet(
        flags.sheet, source, target, results,
        absl::StrCat(source.description, " -> ", fs::path(flags.target).filename().string())));
    std::printf("wrote %s\n", flags.sheet.c_str());
  }
  return absl::OkStatus();
}

absl::Status WriteColoredPly(const std::string& path, const Mesh& mesh,
                             const std::vector<render::Rgb8>& colors) {
  std::ofstream out(path);
  if (!out) return absl::InvalidArgumentError("cannot write " + path);
  out << "ply\nformat ascii 1.0\ncomment rigless predicted parts\nelement vertex "
      << mesh.num_vertices()
      << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n"
         "property uchar green\nproperty uchar blue\nelement face "
      << mesh.num_faces() << "\nproperty list uchar int vertex_indices\nend_header\n";
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    out << mesh.vertices(i, 0) << ' ' << mesh.vertices(i, 1) << ' ' << mesh.vertices(i, 2) << ' '
        << int(colors[i].r) << ' ' << int(colors[i].g) << ' ' << int(colors[i].b) << '\n';
  }
  for (int f = 0; f < mesh.num_faces(); ++f) {
    out << "3 " << mesh.faces(f, 0) << ' ' << mesh.faces(f, 1) << ' ' << mesh.faces(f, 2) << '\n';
  }
  return out ? absl::OkStatus() : absl::InternalError("writing " + path + " failed");
}

struct SkinningFlags {
  std::string mesh;
  std::string out;
  ConnectionFlags connection;
};

absl::Status Skinning(const SkinningFlags& flags) {
  RIGLESS_ASSIGN_OR_RETURN(Mesh mesh, LoadRest(flags.mesh));
  RIGLESS_ASSIGN_OR_RETURN(Connection connection, Connect(flags.connection));
  RIGLESS_ASSIGN_OR_RETURN(MeshRef ref, Client::EncodeMesh(mesh, flags.mesh));
  RIGLESS_ASSIGN_OR_RETURN(v1::GetSkinningResponse skinning, connection.client->Skinning(ref));
  std::vector<int> parts(skinning.dominant_part().begin(), skinning.dominant_part().end());
  const std::vector<render::Rgb8> colors = render::PartColors(parts);
  const std::string& out = flags.out;
  const std::string ext = absl::AsciiStrToLower(fs::path(out).extension().string());
  if (ext == ".ply") {
    RIGLESS_RETURN_IF_ERROR(WriteColoredPly(out, mesh, colors));
  } else if (ext == ".png") {
    std::vector<std::vector<render::SheetTile>> rows = {
        {{&mesh, colors, render::View::kFront, "front", 0},
         {&mesh, colors, render::View::kSide, "side", 0},
         {&mesh, colors, render::View::kBack, "back", 0}}};
    render::ContactSheetOptions options;
    options.tile_width = options.tile_height = 384;
    options.title = absl::StrCat(fs::path(flags.mesh).filename().string(), ": ",
                                 skinning.num_parts(), " predicted parts");
    RIGLESS_ASSIGN_OR_RETURN(render::Image image, render::RenderContactSheet(rows, options));
    RIGLESS_RETURN_IF_ERROR(render::WritePng(image, out));
  } else {
    return absl::InvalidArgumentError("--out must end in .png or .ply, got '" + out + "'");
  }
  std::set<int> used(parts.begin(), parts.end());
  std::printf("%s: %d vertices, %zu of %u parts used; wrote %s\n", flags.mesh.c_str(),
              mesh.num_vertices(), used.size(), skinning.num_parts(), out.c_str());
  return absl::OkStatus();
}

// rigless info FILE: what the file holds.
absl::Status InfoFile(const std::string& path) {
  absl::StatusOr<std::string> text = DescribeAssetFile(path);
  if (!text.ok()) return absl::InvalidArgumentError(text.status().message());
  std::printf("%s", text->c_str());
  return absl::OkStatus();
}

struct HealthFlags {
  ConnectionFlags connection;
  double timeout = 5;
};

absl::Status Health(const HealthFlags& flags) {
  RIGLESS_ASSIGN_OR_RETURN(Connection connection, Connect(flags.connection));
  RIGLESS_ASSIGN_OR_RETURN(
      std::string status,
      connection.client->Health(std::chrono::milliseconds(int64_t(flags.timeout * 1000))));
  std::printf("%s\n", status.c_str());
  if (status != "SERVING") return absl::UnavailableError("server is " + status);
  return absl::OkStatus();
}

struct InfoFlags {
  std::string file;
  ConnectionFlags connection;
};

// rigless info FILE, or rigless info --server ADDR.
absl::Status Info(const InfoFlags& flags) {
  if (!flags.file.empty()) return InfoFile(flags.file);
  RIGLESS_ASSIGN_OR_RETURN(Connection connection, Connect(flags.connection));
  RIGLESS_ASSIGN_OR_RETURN(v1::ModelInfo model, connection.client->ModelInfo());
  std::printf("%s", model.DebugString().c_str());
  return absl::OkStatus();
}

constexpr char kExitCodes[] =
    "exit codes:\n"
    "  0  success\n"
    "  1  the work failed: a server error or an unreachable server, a file that cannot be\n"
    "     written, a server that is not SERVING (health)\n"
    "  2  usage or input error, before or without doing the work: an unknown command or\n"
    "     flag, a bad value, an unknown output extension, a missing or unreadable input\n"
    "     file, an input that is not valid (bad mesh, no clip of that name)";

void AddRetarget(CLI::App& app, RetargetFlags* f) {
  CLI::App* c = app.add_subcommand(
      "retarget", "transfer the motion of an animated source onto a target character");
  c->add_option("--source", f->source.source,
                "a skinned, animated character assimp reads (glTF/GLB, FBX, X, DAE, ...); or "
                "motion capture (.bvh: a body of prisms along its bones drives the target); or a "
                "folder of posed OBJ/PLY frames (sorted by name) in the vertex order of "
                "--source-rest")
      ->required();
  AddSourceFlags(*c, &f->source);
  c->add_option("--target", f->target,
                "the character to pose: a mesh (OBJ, PLY, OFF, STL) or any file assimp reads")
      ->required();
  c->add_option("--out", f->out,
                ".glb/.gltf (glTF), .fbx, .dae (COLLADA): the target file itself, every mesh, "
                "material, texture and UV kept, with a skin of one joint per part and one "
                "animation; or DIR/: one OBJ per frame (frame_0000.obj, ...) in target vertex "
                "order (a name without extension, or an existing folder)")
      ->required();
  c->add_option("--output-mode", f->output_mode,
                "skinned, or morph: a .glb with one morph target per frame (the rest mesh only: "
                "no materials; about 24 bytes per vertex and frame)")
      ->capture_default_str()
      ->check(CLI::IsMember({"skinned", "morph"}));
  c->add_option("--influences", f->influences,
                "joints per vertex in skinned output: 8 (JOINTS_0/1 and WEIGHTS_0/1) or 4 "
                "(JOINTS_0/WEIGHTS_0 only; a little less exact)")
      ->capture_default_str()
      ->check(CLI::IsMember({4, 8}));
  c->add_option("--sheet", f->sheet,
                "also a contact sheet (PNG): source frames above, results below");
  c->add_flag("--analytic", f->analytic, "the analytic baseline (no decoder)");
  c->add_option("--refine", f->refine, "edge-length refinement iterations on the target")
      ->capture_default_str()
      ->check(CLI::Range(0, 50));
  c->add_option("--smoothing", f->smoothing, "temporal smoothing of the part transforms")
      ->capture_default_str()
      ->check(CLI::Range(0.0f, 0.95f));
  c->add_option("--wire", f->wire,
                "what each result frame carries from the server: vertices, or part-transforms (K "
                "part transforms, posed here with the server's LBS after the target's skin came "
                "once: a few hundred bytes per frame whatever the target's size, same error bound)")
      ->capture_default_str()
      ->check(CLI::IsMember({"vertices", "part-transforms"}));
  AddConnectionFlags(*c, &f->connection, /*model=*/true);
}

void AddSkinning(CLI::App& app, SkinningFlags* f) {
  CLI::App* c = app.add_subcommand(
      "skinning",
      "the predicted parts of a mesh, coloured: every vertex of MESH (OBJ, PLY, OFF, STL or any "
      "file assimp reads) by its most weighted part (same colour = same part across "
      "characters); .png: front, side and back renders; .ply: the mesh with per-vertex colours "
      "for a DCC tool");
  c->add_option("MESH", f->mesh, "the mesh")->required();
  c->add_option("--out", f->out, "parts.png or parts.ply")->required();
  AddConnectionFlags(*c, &f->connection, /*model=*/true);
}

void AddHealth(CLI::App& app, HealthFlags* f) {
  CLI::App* c =
      app.add_subcommand("health", "check a server's gRPC health; exit 0 iff it is SERVING");
  AddConnectionFlags(*c, &f->connection, /*model=*/false);
  c->get_option("--server")->required();
  c->add_option("--timeout", f->timeout, "seconds to wait for the answer")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
}

void AddInfo(CLI::App& app, InfoFlags* f) {
  CLI::App* c = app.add_subcommand(
      "info",
      "what a file holds (meshes, primitives, materials, skeleton, clips): rigless info FILE; "
      "or a server's model and limits: rigless info --server ADDR");
  CLI::Option* file = c->add_option("FILE", f->file, "a mesh, character or BVH file");
  AddConnectionFlags(*c, &f->connection, /*model=*/false);
  file->excludes(c->get_option("--server"));
  c->require_option(1, 0);
}

int Main(int argc, char** argv) {
  CLI::App app("rigless: skeleton-free pose transfer (docs/service.md)", "rigless");
  app.set_version_flag("--version", std::string("rigless ") + kVersion);
  app.footer(kExitCodes);
  app.require_subcommand(1);
  RetargetFlags retarget;
  SkinningFlags skinning;
  HealthFlags health;
  InfoFlags info;
  server::ServerCommandLine serve;
  AddRetarget(app, &retarget);
  AddSkinning(app, &skinning);
  CLI::App* serve_command = app.add_subcommand("serve", "run the server (as rigless-server)");
  server::AddServerFlags(*serve_command, &serve);
  AddHealth(app, &health);
  AddInfo(app, &info);
  if (std::optional<int> exit = cli::Parse(app, argc, argv)) return *exit;

  const std::string command = app.get_subcommands().front()->get_name();
  if (command == "serve") return server::RunServerProcess(serve);
  absl::Status status;
  if (command == "retarget") {
    status = Retarget(retarget);
  } else if (command == "skinning") {
    status = Skinning(skinning);
  } else if (command == "health") {
    status = Health(health);
  } else {
    status = Info(info);
  }
  return cli::Finish("rigless " + command, status);
}

}  // namespace
}  // namespace rigless::tool

int main(int argc, char** argv) { return rigless::tool::Main(argc, argv); }
