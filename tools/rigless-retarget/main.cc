// rigless-retarget: transfers the motion of an animated character's clip onto a
// target character, in process, with a model file, and writes one OBJ per frame
// plus a contact sheet (source frames above, retargeted frames below).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/io/character.h"
#include "core/io/mesh_io.h"
#include "core/model/network.h"
#include "core/render/contact_sheet.h"
#include "core/render/palette.h"
#include "core/retarget/retargeter.h"

namespace {

constexpr char kUsage[] =
    "usage: rigless-retarget --model WEIGHTS --source ANIMATED_FILE [--clip NAME]\n"
    "                        --target MESH_OR_CHARACTER --out DIR [--frames N] [--fps F]\n"
    "\n"
    "Transfers the source's clip onto the target with the network in WEIGHTS and writes\n"
    "DIR/frame_000.obj ... (target vertex order and units), DIR/sheet.png (source frames\n"
    "above, retargeted frames below) and DIR/parts.png (predicted parts of both rests).\n"
    "\n"
    "  --model WEIGHTS   a rigless weights file (models/default/model.safetensors)\n"
    "  --source FILE     a skinned, animated character (glTF, FBX, X, ... via assimp)\n"
    "  --clip NAME       the clip to transfer (default: the source's first clip)\n"
    "  --target FILE     a mesh (OBJ, PLY, OFF, STL) or a character file (its rest mesh)\n"
    "  --out DIR         output folder (created)\n"
    "  --frames N        frames sampled evenly over the clip for the OBJs (default 24);\n"
    "                    the sheet shows at most 8 of them\n";

absl::StatusOr<rigless::Mesh> LoadRest(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".obj" || ext == ".ply" || ext == ".off" || ext == ".stl") {
    return rigless::ReadMesh(path);
  }
  absl::StatusOr<rigless::Character> character = rigless::LoadCharacter(path);
  if (!character.ok()) return character.status();
  return std::move(character->rest);
}

int Fail(const absl::Status& status) {
  std::cerr << "rigless-retarget: " << status.message() << "\n";
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  std::string model, source_path, clip_name, target_path, out_dir;
  int frames = 24;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::cout << kUsage;
      return 0;
    }
    if (i + 1 >= argc) {
      std::cerr << "rigless-retarget: " << arg << " needs a value\n\n" << kUsage;
      return 2;
    }
    const std::string value = argv[++i];
    if (arg == "--model") {
      model = value;
    } else if (arg == "--source") {
      source_path = value;
    } else if (arg == "--clip") {
      clip_name = value;
    } else if (arg == "--target") {
      target_path = value;
    } else if (arg == "--out") {
      out_dir = value;
    } else if (arg == "--frames") {
      if (!absl::SimpleAtoi(value, &frames) || frames < 1 || frames > 10000) {
        std::cerr << "rigless-retarget: --frames must be 1..10000, got \"" << value << "\"\n";
        return 2;
      }
    } else {
      std::cerr << "rigless-retarget: unknown argument \"" << arg << "\"\n\n" << kUsage;
      return 2;
    }
  }
  if (model.empty() || source_path.empty() || target_path.empty() || out_dir.empty()) {
    std::cerr << "rigless-retarget: --model, --source, --target and --out are required\n\n"
              << kUsage;
    return 2;
  }

  absl::StatusOr<rigless::PoseTransferNetwork> network = rigless::PoseTransferNetwork::Load(model);
  if (!network.ok()) return Fail(network.status());
  auto retargeter = rigless::Retargeter::Create(
      std::make_shared<const rigless::PoseTransferNetwork>(*std::move(network)));
  if (!retargeter.ok()) return Fail(retargeter.status());

  absl::StatusOr<rigless::Character> source = rigless::LoadCharacter(source_path);
  if (!source.ok()) return Fail(source.status());
  if (source->clips.empty()) return Fail(absl::InvalidArgumentError(source_path + " has no clips"));
  int clip = 0;
  if (!clip_name.empty()) {
    clip = rigless::FindClip(*source, clip_name);
    if (clip < 0) {
      std::string names;
      for (const auto& c : source->clips)
        absl::StrAppend(&names, names.empty() ? "" : ", ", c.name);
      return Fail(absl::NotFoundError(
          absl::StrCat(source_path, " has no clip '", clip_name, "'; its clips: ", names)));
    }
  }
  absl::StatusOr<rigless::Mesh> target = LoadRest(target_path);
  if (!target.ok()) return Fail(target.status());

  using Clock = std::chrono::steady_clock;
  const auto prepare_start = Clock::now();
  auto prepared_source = (*retargeter)->PrepareMesh(source->rest, "source " + source_path);
  if (!prepared_source.ok()) return Fail(prepared_source.status());
  auto prepared_target = (*retargeter)->PrepareMesh(*target, "target " + target_path);
  if (!prepared_target.ok()) return Fail(prepared_target.status());
  const double prepare_s = std::chrono::duration<double>(Clock::now() - prepare_start).count();
  std::printf(
      "prepared source (%d vertices, proxy %d faces) and target (%d vertices, proxy %d "
      "faces) in %.2f s\n",
      source->rest.num_vertices(), (*prepared_source)->proxy.mesh.num_faces(),
      target->num_vertices(), (*prepared_target)->proxy.mesh.num_faces(), prepare_s);

  std::error_code error;
  std::filesystem::create_directories(out_dir, error);
  if (error) return Fail(absl::InvalidArgumentError("cannot create " + out_dir));

  const rigless::AnimationClip& c = source->clips[clip];
  std::vector<rigless::Mesh> source_frames, result_frames;
  std::vector<double> times;
  double transfer_s = 0;
  for (int f = 0; f < frames; ++f) {
    const double t = c.start_s + (frames == 1 ? 0.0 : c.duration_s * f / (frames - 1));
    rigless::Vertices posed = rigless::PoseAtTime(*source, clip, t);
    const auto start = Clock::now();
    absl::StatusOr<rigless::Vertices> result =
        (*retargeter)->Transfer(**prepared_source, posed, **prepared_target);
    transfer_s += std::chrono::duration<double>(Clock::now() - start).count();
    if (!result.ok()) return Fail(result.status());
    rigless::Mesh out_mesh{*std::move(result), target->faces};
    const std::filesystem::path obj =
        std::filesystem::path(out_dir) / absl::StrFormat("frame_%03d.obj", f);
    if (absl::Status s = rigless::WriteMesh(obj, out_mesh); !s.ok()) return Fail(s);
    source_frames.push_back(rigless::Mesh{std::move(posed), source->rest.faces});
    result_frames.push_back(std::move(out_mesh));
    times.push_back(t);
    std::fprintf(stderr, "\rframe %d/%d", f + 1, frames);
  }
  std::fprintf(stderr, "\n");
  std::printf("transferred %d frames of '%s' in %.3f s (%.1f ms per frame, %.1f frames/s)\n",
              frames, c.name.c_str(), transfer_s, 1e3 * transfer_s / frames, frames / transfer_s);

  // Sheet: up to 8 evenly chosen frames; source above (its own scale), result below.
  std::vector<std::vector<rigless::render::SheetTile>> rows(2);
  const int shown = std::min(frames, 8);
  for (int k = 0; k < shown; ++k) {
    const int f = shown == 1 ? 0 : k * (frames - 1) / (shown - 1);
    const std::string label = absl::StrFormat("t=%.2fs", times[f]);
    rows[0].push_back({&source_frames[f], {}, rigless::render::View::kFront, "source " + label, 0});
    rows[1].push_back({&result_frames[f], {}, rigless::render::View::kFront, "result " + label, 1});
  }
  rigless::render::ContactSheetOptions options;
  options.tile_width = options.tile_height = 256;
  options.title = absl::StrCat(std::filesystem::path(source_path).filename().string(), " '", c.name,
                               "' -> ", std::filesystem::path(target_path).filename().string());
  absl::StatusOr<rigless::render::Image> sheet = rigless::render::RenderContactSheet(rows, options);
  if (!sheet.ok()) return Fail(sheet.status());
  const std::filesystem::path sheet_path = std::filesystem::path(out_dir) / "sheet.png";
  if (absl::Status s = rigless::render::WritePng(*sheet, sheet_path); !s.ok()) return Fail(s);

  // Parts: the network's predicted parts on both rest meshes (corresponding colours).
  const std::vector<int32_t> source_parts = (*prepared_source)->PartIds();
  const std::vector<int32_t> target_parts = (*prepared_target)->PartIds();
  const std::vector<rigless::render::Rgb8> source_colors =
      rigless::render::PartColors(source_parts);
  const std::vector<rigless::render::Rgb8> target_colors =
      rigless::render::PartColors(target_parts);
  std::vector<std::vector<rigless::render::SheetTile>> part_rows = {
      {{&source->rest, source_colors, rigless::render::View::kFront, "source parts", 0},
       {target.operator->(), target_colors, rigless::render::View::kFront, "target parts", 1},
       {&source->rest, source_colors, rigless::render::View::kSide, "source parts (side)", 0},
       {target.operator->(), target_colors, rigless::render::View::kSide, "target parts (side)",
        1}}};
  options.title = "predicted parts (same colour = same part)";
  absl::StatusOr<rigless::render::Image> parts =
      rigless::render::RenderContactSheet(part_rows, options);
  if (!parts.ok()) return Fail(parts.status());
  const std::filesystem::path parts_path = std::filesystem::path(out_dir) / "parts.png";
  if (absl::Status s = rigless::render::WritePng(*parts, parts_path); !s.ok()) return Fail(s);
  std::printf("wrote %d OBJ frames, %s and %s\n", frames, sheet_path.c_str(), parts_path.c_str());
  return 0;
}
