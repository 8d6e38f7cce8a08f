// rigless-render: draws meshes, clip frames or an evaluation case as a PNG contact sheet.
// Run with --help for usage; docs/rendering.md has examples.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "cli/cli.h"
#include "core/base/status_macros.h"
#include "core/eval/manifest.h"
#include "core/geometry/mesh.h"
#include "core/io/character.h"
#include "core/io/mesh_io.h"
#include "core/render/contact_sheet.h"
#include "core/render/image.h"
#include "core/render/palette.h"

namespace rigless {
namespace {

using render::ContactSheetOptions;
using render::Rgb8;
using render::SheetTile;
using render::View;

constexpr char kDescription[] =
    R"(rigless-render: draw meshes as a PNG contact sheet, in one of three modes.
  rigless-render --out sheet.png [options] MESH[:LABEL] ... [--parts MESH=PARTS.txt]
      Meshes side by side (OBJ, PLY, OFF, STL), one column each; --parts colours the mesh
      MESH (as given, without its label) by a per-vertex part file (one integer per line).
  rigless-render --out strip.png [options] --character FILE.glb --clip NAME [--frames 8]
      A clip's frames at evenly spaced times from its first to its last key, labelled with the
      time in seconds.
  rigless-render --out case.png [options] --manifest manifest.jsonl --case ID [--prediction P.obj]
      An evaluation case: source posed | target rest | prediction | ground truth (the
      prediction column is left out without --prediction). Coloured by the case's
      ground-truth parts when the manifest has them (--no-parts: plain grey). The target
      columns share one scale; the source is fitted on its own (its units may differ).)";

constexpr char kFooter[] =
    "Exit status: 0 on success, 1 when rendering fails (unreadable file, unknown clip or "
    "case), 2 for a usage error.";

struct MeshArg {
  std::filesystem::path path;
  std::string label;
  std::optional<std::filesystem::path> parts;
};

struct Args {
  std::filesystem::path out;
  std::vector<MeshArg> meshes;
  std::vector<View> views = {View::kFront};
  ContactSheetOptions sheet;
  bool title_given = false;
  std::optional<std::filesystem::path> character;
  std::string clip;
  int frames = 8;
  std::optional<std::filesystem::path> manifest;
  std::string case_id;
  std::optional<std::filesystem::path> prediction;
  bool use_parts = true;
};

// "dir/a.obj:Label" -> (dir/a.obj, Label); the label defaults to the file name. A colon
// followed by a '/' belongs to the path.
MeshArg ParseMeshArg(const std::string& arg) {
  const size_t colon = arg.rfind(':');
  if (colon != std::string::npos && arg.substr(colon).find('/') == std::string::npos) {
    return {std::filesystem::path(arg.substr(0, colon)), arg.substr(colon + 1), {}};
  }
  const std::filesystem::path path(arg);
  return {path, path.filename().string(), {}};
}

// The flags as given, before they are checked against each other (Resolve).
struct Flags {
  std::vector<std::string> meshes;
  std::vector<std::string> parts;  // MESH=PARTS.txt
  std::string views = "front";
  std::string scale = "sheet";
  int size = 384;
};

void AddFlags(CLI::App& app, Flags& flags, Args& args) {
  app.add_option("MESH", flags.meshes, "meshes side by side, each MESH[:LABEL]");
  app.add_option("--out", args.out, "the PNG to write")->required();
  app.add_option("--parts", flags.parts,
                 "MESH=PARTS.txt: colour that mesh by a per-vertex part file (repeatable)")
      // One value per --parts: the meshes after it are positional, not more part files.
      ->allow_extra_args(false);
  app.add_option("--views", flags.views,
                 "comma-separated views, one row each: front, side (from +X), three-quarter "
                 "(3q), back, top")
      ->capture_default_str();
  app.add_option("--size", flags.size, "tile size in pixels, square")
      ->capture_default_str()
      ->check(CLI::Range(16, 4096));
  app.add_option("--scale", flags.scale,
                 "which tiles share one scale: sheet (all sizes comparable), row, tile")
      ->capture_default_str()
      ->check(CLI::IsMember({"sheet", "row", "tile"}));
  app.add_option_function<std::string>(
      "--title",
      [&args](const std::string& title) {
        args.sheet.title = title;
        args.title_given = true;
      },
      "line above the grid (default: the case id, or character and clip)");
  app.add_option_function<std::string>(
      "--character", [&args](const std::string& path) { args.character = path; },
      "a character file: its clip as a strip");
  app.add_option("--clip", args.clip, "the clip of --character");
  app.add_option("--frames", args.frames, "frames of the clip")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  app.add_option_function<std::string>(
      "--manifest", [&args](const std::string& path) { args.manifest = path; },
      "an evaluation manifest: one of its cases");
  app.add_option("--case", args.case_id, "the case of --manifest");
  app.add_option_function<std::string>(
      "--prediction", [&args](const std::string& path) { args.prediction = path; },
      "a predicted target for the case");
  app.add_flag_callback(
      "--no-parts", [&args] { args.use_parts = false; }, "do not colour by parts (manifest mode)");
}

// What CLI11 cannot check: views, the part files' meshes, which flags go together.
absl::Status Resolve(const Flags& flags, Args& args) {
  args.views.clear();
  for (const std::string& name : std::vector<std::string>(absl::StrSplit(flags.views, ','))) {
    RIGLESS_ASSIGN_OR_RETURN(View view, render::ParseView(name));
    args.views.push_back(view);
  }
  args.sheet.tile_width = args.sheet.tile_height = flags.size;
  args.sheet.scale_mode = flags.scale == "row"    ? render::ScaleMode::kRow
                          : flags.scale == "tile" ? render::ScaleMode::kTile
                                                  : render::ScaleMode::kSheet;
  for (const std::string& mesh : flags.meshes) args.meshes.push_back(ParseMeshArg(mesh));
  for (const std::string& part : flags.parts) {
    const size_t eq = part.rfind('=');
    if (eq == std::string::npos) {
      return absl::InvalidArgumentError(
          absl::StrCat("--parts ", part, ": expected MESH=PARTS.txt"));
    }
    const std::filesystem::path mesh = part.substr(0, eq);
    auto it = std::find_if(args.meshes.begin(), args.meshes.end(),
                           [&mesh](const MeshArg& m) { return m.path == mesh; });
    if (it == args.meshes.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--parts ", part, ": no mesh ", mesh.string(), " is given"));
    }
    it->parts = std::filesystem::path(part.substr(eq + 1));
  }
  const int modes = !args.meshes.empty() + args.character.has_value() + args.manifest.has_value();
  if (modes != 1) {
    return absl::InvalidArgumentError(
        "give exactly one of: mesh files, --character FILE, or --manifest FILE");
  }
  if (args.character && args.clip.empty()) {
    return absl::InvalidArgumentError("--character needs --clip NAME");
  }
  if (args.manifest && args.case_id.empty()) {
    return absl::InvalidArgumentError("--manifest needs --case ID");
  }
  return absl::OkStatus();
}

// Meshes and colours that the tiles point into: complete before the first tile is made.
struct Scene {
  std::vector<Mesh> meshes;
  std::vector<std::vector<Rgb8>> colors;  // one entry per mesh, empty = uniform
  std::vector<std::string> labels;
  std::vector<int> scale_groups;
};

absl::StatusOr<std::vector<Rgb8>> ReadPartColors(const std::filesystem::path& parts,
                                                 const Mesh& mesh,
                                                 const std::filesystem::path& mesh_path) {
  absl::StatusOr<std::vector<int32_t>> ids = ReadPartsFile(parts, mesh.num_vertices());
  if (!ids.ok()) {
    return absl::Status(ids.status().code(), absl::StrCat("parts for ", mesh_path.string(), ": ",
                                                          ids.status().message()));
  }
  return render::PartColors(std::vector<int>(ids->begin(), ids->end()));
}

absl::Status LoadMeshes(const Args& args, Scene& scene) {
  for (const MeshArg& m : args.meshes) {
    RIGLESS_ASSIGN_OR_RETURN(Mesh mesh, ReadMesh(m.path));
    std::vector<Rgb8> colors;
    if (m.parts) {
      RIGLESS_ASSIGN_OR_RETURN(colors, ReadPartColors(*m.parts, mesh, m.path));
    }
    scene.meshes.push_back(std::move(mesh));
    scene.colors.push_back(std::move(colors));
    scene.labels.push_back(m.label);
    scene.scale_groups.push_back(0);
  }
  return absl::OkStatus();
}

absl::Status LoadClipFrames(Args& args, Scene& scene) {
  RIGLESS_ASSIGN_OR_RETURN(Character character, LoadCharacter(*args.character));
  const int clip = FindClip(character, args.clip);
  if (clip < 0) {
    std::vector<std::string> names;
    for (const AnimationClip& c : character.clips) names.push_back(c.name);
    return absl::NotFoundError(absl::StrCat(args.character->string(), " has no clip '", args.clip,
                                            "'; its ", names.size(),
                                            " clips: ", absl::StrJoin(names, ", ")));
  }
  // A clip's keys need not start at 0 (times are the file's); sample from its first key.
  const AnimationClip& c = character.clips[clip];
  double start = c.duration_s;
  for (const JointTrack& track : c.tracks) {
    for (const std::vector<double>* times :
         {&track.translation_times, &track.rotation_times, &track.scale_times}) {
      if (!times->empty()) start = std::min(start, times->front());
    }
  }
  const double duration = c.duration_s;
  for (int f = 0; f < args.frames; ++f) {
    const double t = args.frames == 1 ? start : start + (duration - start) * f / (args.frames - 1);
    Mesh frame;
    frame.vertices = PoseAtTime(character, clip, t);
    frame.faces = character.rest.faces;
    scene.meshes.push_back(std::move(frame));
    scene.colors.emplace_back();
    scene.labels.push_back(absl::StrFormat("#%d t=%.2fs", f, t));
    scene.scale_groups.push_back(0);
  }
  if (!args.title_given) {
    args.sheet.title = absl::StrFormat("%s / %s (%.2fs, %d frames)", character.name, args.clip,
                                       duration, args.frames);
  }
  return absl::OkStatus();
}

absl::Status LoadCase(Args& args, Scene& scene) {
  RIGLESS_ASSIGN_OR_RETURN(std::vector<EvalCase> cases, ReadManifest(*args.manifest));
  const EvalCase* c = nullptr;
  for (const EvalCase& e : cases) {
    if (e.id == args.case_id) c = &e;
  }
  if (c == nullptr) {
    return absl::NotFoundError(absl::StrCat("no case '", args.case_id, "' in ",
                                            args.manifest->string(), " (", cases.size(),
                                            " cases; the first is '", cases.front().id, "')"));
  }
  struct Column {
    std::filesystem::path mesh;
    std::string label;
    const std::optional<std::filesystem::path>* parts;
    int scale_group;  // the source may be in other units than the target
  };
  std::vector<Column> columns = {{c->source_posed, "source posed", &c->source_parts, 1},
                                 {c->target_rest, "target rest", &c->target_parts, 0}};
  if (args.prediction) columns.push_back({*args.prediction, "prediction", &c->target_parts, 0});
  columns.push_back({c->target_posed, "ground truth", &c->target_parts, 0});
  for (const Column& col : columns) {
    RIGLESS_ASSIGN_OR_RETURN(Mesh mesh, ReadMesh(col.mesh));
    std::vector<Rgb8> colors;
    if (args.use_parts && col.parts->has_value()) {
      RIGLESS_ASSIGN_OR_RETURN(colors, ReadPartColors(**col.parts, mesh, col.mesh));
    }
    scene.meshes.push_back(std::move(mesh));
    scene.colors.push_back(std::move(colors));
    scene.labels.push_back(col.label);
    scene.scale_groups.push_back(col.scale_group);
  }
  if (!args.title_given) args.sheet.title = absl::StrCat(c->id, "  [", c->group, "]");
  return absl::OkStatus();
}

absl::Status Run(Args& args) {
  Scene scene;
  if (!args.meshes.empty()) {
    RIGLESS_RETURN_IF_ERROR(LoadMeshes(args, scene));
  } else if (args.character) {
    RIGLESS_RETURN_IF_ERROR(LoadClipFrames(args, scene));
  } else {
    RIGLESS_RETURN_IF_ERROR(LoadCase(args, scene));
  }
  std::vector<std::vector<SheetTile>> rows;
  for (View view : args.views) {
    std::vector<SheetTile>& row = rows.emplace_back();
    for (size_t i = 0; i < scene.meshes.size(); ++i) {
      // The first column names the row's view; repeating it in every tile costs label space.
      std::string label = scene.labels[i];
      if (args.views.size() > 1 && i == 0) {
        label = absl::StrCat(std::string(render::ViewName(view)), ": ", label);
      }
      row.push_back(
          {&scene.meshes[i], scene.colors[i], view, std::move(label), scene.scale_groups[i]});
    }
  }
  RIGLESS_ASSIGN_OR_RETURN(render::Image image, render::RenderContactSheet(rows, args.sheet));
  return render::WritePng(image, args.out);
}

}  // namespace
}  // namespace rigless

int main(int argc, char** argv) {
  rigless::Args args;
  rigless::Flags flags;
  CLI::App app(rigless::kDescription, "rigless-render");
  app.footer(rigless::kFooter);
  rigless::AddFlags(app, flags, args);
  if (std::optional<int> exit = rigless::cli::Parse(app, argc, argv)) return *exit;
  if (const absl::Status resolved = rigless::Resolve(flags, args); !resolved.ok()) {
    std::fprintf(stderr, "rigless-render: %s (see --help)\n",
                 std::string(resolved.message()).c_str());
    return rigless::cli::kExitUsage;
  }
  const absl::Status status = rigless::Run(args);
  if (!status.ok()) {
    std::fprintf(stderr, "rigless-render: %s\n", std::string(status.message()).c_str());
    return rigless::cli::kExitFailed;
  }
  std::printf("wrote %s\n", args.out.string().c_str());
  return rigless::cli::kExitOk;
}
