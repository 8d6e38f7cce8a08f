// Evaluation-case manifests (docs/evaluation.md): a folder with manifest.jsonl, one
// JSON object per line naming the meshes of one pose-transfer case.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace rigless {

// One case. Paths are absolute or relative to the working directory: the reader has
// already resolved them against the manifest's folder. Files are not opened.
struct EvalCase {
  std::string id;     // unique within a manifest, e.g. "kaykit/Knight-Mage/Block_t1.067"
  std::string group;  // e.g. "same-skeleton/humanoid"
  std::filesystem::path source_rest;
  std::filesystem::path source_posed;
  std::filesystem::path target_rest;
  std::filesystem::path target_posed;                 // the ground truth
  std::optional<std::filesystem::path> source_parts;  // one int per vertex, optional
  std::optional<std::filesystem::path> target_parts;
  std::string meta_json;  // the `meta` object re-serialised, "" when absent
  int line = 0;           // 1-based line in the manifest, for messages
};

// Parses manifest text. Blank lines are skipped; unknown fields are ignored (the
// format grows additively). Relative paths are resolved against `base_dir`.
// InvalidArgument, naming `<source_name>:<line>` and the field, when a line is not a
// JSON object, a required field (id, group, source_rest, source_posed, target_rest,
// target_posed) is missing, not a string or empty, an optional *_parts field is
// present but not a string, or an id repeats (the message names the first line).
absl::StatusOr<std::vector<EvalCase>> ParseManifest(std::string_view text,
                                                    const std::filesystem::path& base_dir,
                                                    std::string_view source_name);

// Reads `manifest` (usually <set>/manifest.jsonl) and parses it with its folder as
// base. NotFound if the file cannot be opened; otherwise as ParseManifest. A
// manifest without any case is InvalidArgument.
absl::StatusOr<std::vector<EvalCase>> ReadManifest(const std::filesystem::path& manifest);

// A clip-sequence case (docs/evaluation.md, "Clip sequences"; ../shared/eval/dev-seq):
// every frame of a clip on a source and the ground truth on a target, as folders of
// frame_NNNN.obj (SequenceFramePath). Paths resolved as in EvalCase; files not opened.
struct SequenceCase {
  std::string id;     // unique within a manifest, e.g. "seq/Knight-Mage/Walking_A"
  std::string group;  // e.g. "sequence/humanoid"
  std::filesystem::path source_rest;
  std::filesystem::path target_rest;
  std::filesystem::path source_frames;  // folder: frame_0000.obj .. frame_<frames−1>.obj
  std::filesystem::path target_frames;  // the ground truth, same numbering
  int frames = 0;                       // ≥ kMinSequenceFrames
  double fps = 0;                       // frames per second, 0 when the manifest omits it
  std::optional<std::filesystem::path> source_parts;  // optional, as in EvalCase
  std::optional<std::filesystem::path> target_parts;
  std::string meta_json;  // the `meta` object re-serialised, "" when absent
  int line = 0;           // 1-based line in the manifest, for messages
};

// Acceleration needs three consecutive frames.
inline constexpr int kMinSequenceFrames = 3;

// As ParseManifest, for clip manifests: required id, group, source_rest, target_rest,
// source_frames, target_frames (non-empty strings) and frames (an integer ≥
// kMinSequenceFrames); optional fps (a number > 0) and *_parts. Errors name
// `<source_name>:<line>` and the field; a repeated id names the first line.
absl::StatusOr<std::vector<SequenceCase>> ParseSequenceManifest(
    std::string_view text, const std::filesystem::path& base_dir, std::string_view source_name);

// As ReadManifest, for clip manifests.
absl::StatusOr<std::vector<SequenceCase>> ReadSequenceManifest(
    const std::filesystem::path& manifest);

// `folder`/frame_NNNN.obj (four digits at least: frame_0007.obj).
std::filesystem::path SequenceFramePath(const std::filesystem::path& folder, int frame);

// Frame `frame` of a clip as a single-frame case, what a Predictor sees: id
// "<clip id>/frame_NNNN", source_posed and target_posed the frame files, the rest as in
// the clip.
EvalCase SequenceFrameCase(const SequenceCase& sequence, int frame);

// Reads a parts file: one integer ≥ 0 per line, one line per vertex (blank lines
// ignored). If `expected_count` ≥ 0 the number of ids must equal it. NotFound if the
// file cannot be opened; InvalidArgument naming the file and line for a bad integer,
// or the file and both counts for a count mismatch.
absl::StatusOr<std::vector<int32_t>> ReadPartsFile(const std::filesystem::path& path,
                                                   int expected_count = -1);

}  // namespace rigless
