// rigless-render: draws meshes, clip frames or an evaluation case as a PNG contact sheet.
// Run with --help for usage; docs/rendering.md has examples.
#include <algorithm>
#include <charconv>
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

constexpr char kUsage[] = R"(rigless-render: draw meshes as a PNG contact sheet.

Usage:
  rigless-render --out sheet.png [options] MESH[:LABEL] [--parts PARTS.txt] MESH[:LABEL] ...
      Meshes side by side (OBJ, PLY, OFF, STL), one column each. --parts after a mesh colours
      that mesh by a per-vertex part file (one integer per line).
  rigless-render --out strip.png [options] --character FILE.glb --clip NAME [--frames 8]
      A clip's frames at evenly spaced times from its first to its last key, labelled with the
      time in seconds.
  rigless-render --out case.png [options] --manifest manifest.jsonl --case ID [--prediction P.obj]
      An evaluation case: source posed | target rest | prediction | ground truth (the
      prediction column is left out without --prediction). Coloured by the case's
      ground-truth parts when the manifest has them (--no-parts: plain grey). The target
      columns share one scale; the source is fitted on its own (its units may differ).

Options:
  --views LIST   comma-separated views, one row each: front, side (from +X), three-quarter (3q),
                 back, top. Default: front.
  --size N       tile size in pixels, square, 16..4096. Default: 384.
  --scale MODE   which tiles share one scale: sheet (default, all sizes comparable), row, tile.
  --title TEXT   line above the grid. Default: the case id, or character and clip.
  --no-parts     do not colour by parts (manifest mode).
  --help         this text.

Exit status: 0 on success, 1 when rendering fails (unreadable file, unknown clip or case),
2 for a usage error.
)";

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

absl::StatusOr<int> ParseInt(const std::string& flag, const std::string& value, int lo, int hi) {
  int v = 0;
  const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
  if (ec != std::errc() || end != value.data() + value.size() || v < lo || v > hi) {
    return absl::InvalidArgumentError(
        absl::StrCat(flag, " needs an integer in [", lo, ", ", hi, "], got '", value, "'"));
  }
  return v;
}

// Usage errors are InvalidArgument; the caller prints them with a hint to --help.
absl::StatusOr<Args> ParseArgs(int argc, char** argv, bool& help) {
  Args args;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> absl::StatusOr<std::string> {
      if (i + 1 >= argc) return absl::InvalidArgumentError(absl::StrCat(a, " needs a value"));
      return std::string(argv[++i]);
    };
    if (a == "--help" || a == "-h") {
      help = true;
      return args;
    } else if (a == "--out") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      args.out = v;
    } else if (a == "--views") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      args.views.clear();
      for (const std::string& name : std::vector<std::string>(absl::StrSplit(v, ','))) {
        RIGLESS_ASSIGN_OR_RETURN(View view, render::ParseView(name));
        args.views.push_back(view);
      }
    } else if (a == "--size") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      RIGLESS_ASSIGN_OR_RETURN(args.sheet.tile_width, ParseInt(a, v, 16, 4096));
      args.sheet.tile_height = args.sheet.tile_width;
    } else if (a == "--scale") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      if (v == "sheet") {
        args.sheet.scale_mode = render::ScaleMode::kSheet;
      } else if (v == "row") {
        args.sheet.scale_mode = render::ScaleMode::kRow;
      } else if (v == "tile") {
        args.sheet.scale_mode = render::ScaleMode::kTile;
      } else {
        return absl::InvalidArgumentError(
            absl::StrCat("--scale must be sheet, row or tile, got '", v, "'"));
      }
    } else if (a == "--title") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      args.sheet.title = v;
      args.title_given = true;
    } else if (a == "--parts") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      if (args.meshes.empty()) {
        return absl::InvalidArgumentError("--parts must follow the mesh it colours");
      }
      args.meshes.back().parts = std::filesystem::path(v);
    } else if (a == "--character") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      args.character = std::filesystem::path(v);
    } else if (a == "--clip") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      args.clip = v;
    } else if (a == "--frames") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      RIGLESS_ASSIGN_OR_RETURN(args.frames, ParseInt(a, v, 1, 64));
    } else if (a == "--manifest") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      args.manifest = std::filesystem::path(v);
    } else if (a == "--case") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      args.case_id = v;
    } else if (a == "--prediction") {
      RIGLESS_ASSIGN_OR_RETURN(std::string v, value());
      args.prediction = std::filesystem::path(v);
    } else if (a == "--no-parts") {
      args.use_parts = false;
    } else if (a.starts_with("-")) {
      return absl::InvalidArgumentError(absl::StrCat("unknown option ", a));
    } else {
      args.meshes.push_back(ParseMeshArg(a));
    }
  }
  if (args.out.empty()) return absl::InvalidArgumentError("--out FILE.png is required");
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
  return args;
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
  bool help = false;
  absl::StatusOr<rigless::Args> args = rigless::ParseArgs(argc, argv, help);
  if (help) {
    std::fputs(rigless::kUsage, stdout);
    return 0;
  }
  if (!args.ok()) {
    std::fprintf(stderr, "rigless-render: %s\n(run rigless-render --help for usage)\n",
                 std::string(args.status().message()).c_str());
    return 2;
  }
  const absl::Status status = rigless::Run(*args);
  if (!status.ok()) {
    std::fprintf(stderr, "rigless-render: %s\n", std::string(status.message()).c_str());
    return 1;
  }
  std::printf("wrote %s\n", args->out.string().c_str());
  return 0;
}
