#include "core/eval/manifest.h"

#include <charconv>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "core/base/status_macros.h"

namespace rigless {
namespace {

using Json = nlohmann::json;

absl::StatusOr<std::string> ReadText(const std::filesystem::path& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open ", what, " ", path.string()));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return absl::DataLossError(absl::StrCat("error reading ", path.string()));
  return std::move(text).str();
}

std::filesystem::path Resolve(const std::filesystem::path& base, const std::string& value) {
  const std::filesystem::path p(value);
  return p.is_absolute() ? p : (base / p).lexically_normal();
}

// One manifest line's JSON object with the field readers both manifest kinds use;
// every error names `<source>:<line>` and the field.
class ManifestLine {
 public:
  ManifestLine(const Json& object, std::string where, const std::filesystem::path& base_dir)
      : object_(object), where_(std::move(where)), base_dir_(base_dir) {}

  absl::StatusOr<std::string> Required(const char* field) const {
    const auto it = object_.find(field);
    if (it == object_.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where_, ": missing required field \"", field, "\""));
    }
    if (!it->is_string() || it->get_ref<const std::string&>().empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where_, ": field \"", field, "\" must be a non-empty string"));
    }
    return it->get<std::string>();
  }

  absl::StatusOr<std::filesystem::path> RequiredPath(const char* field) const {
    absl::StatusOr<std::string> value = Required(field);
    if (!value.ok()) return value.status();
    return Resolve(base_dir_, *value);
  }

  absl::StatusOr<std::optional<std::filesystem::path>> OptionalPath(const char* field) const {
    const auto it = object_.find(field);
    if (it == object_.end() || it->is_null()) return std::nullopt;
    if (!it->is_string() || it->get_ref<const std::string&>().empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where_, ": field \"", field, "\" must be a non-empty string or absent"));
    }
    return Resolve(base_dir_, it->get<std::string>());
  }

  // An integer >= `min`.
  absl::StatusOr<int> RequiredInt(const char* field, int min) const {
    const auto it = object_.find(field);
    if (it == object_.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where_, ": missing required field \"", field, "\""));
    }
    if (!it->is_number_integer() || it->get<int64_t>() < min ||
        it->get<int64_t>() > std::numeric_limits<int>::max()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where_, ": field \"", field, "\" must be an integer >= ", min));
    }
    return static_cast<int>(it->get<int64_t>());
  }

  // A number > 0, or 0 when absent.
  absl::StatusOr<double> OptionalPositive(const char* field) const {
    const auto it = object_.find(field);
    if (it == object_.end() || it->is_null()) return 0.0;
    if (!it->is_number() || !(it->get<double>() > 0)) {
      return absl::InvalidArgumentError(
          absl::StrCat(where_, ": field \"", field, "\" must be a number > 0 or absent"));
    }
    return it->get<double>();
  }

  std::string Meta() const {
    const auto meta = object_.find("meta");
    return meta == object_.end() ? "" : meta->dump();
  }

  const std::string& where() const { return where_; }

 private:
  const Json& object_;
  std::string where_;
  const std::filesystem::path& base_dir_;
};

// Parses every non-blank line with `parse(line, line_number)` into a Case, and rejects
// repeated ids (naming the first line).
template <typename Case, typename Parse>
absl::StatusOr<std::vector<Case>> ParseLines(std::string_view text,
                                             const std::filesystem::path& base_dir,
                                             std::string_view source_name_std, Parse parse) {
  // Debian's abseil has its own string_view type; convert once at the boundary.
  const absl::string_view source_name(source_name_std.data(), source_name_std.size());
  std::vector<Case> cases;
  std::map<std::string, int, std::less<>> first_line_of_id;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(absl::string_view(text.data(), text.size()), '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty()) continue;
    std::string where = absl::StrCat(source_name, ":", line_number);
    const Json object = Json::parse(line.begin(), line.end(), nullptr, /*allow_exceptions=*/false);
    if (object.is_discarded()) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": not valid JSON"));
    }
    if (!object.is_object()) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": expected a JSON object"));
    }
    absl::StatusOr<Case> c = parse(ManifestLine(object, where, base_dir), line_number);
    if (!c.ok()) return c.status();
    const auto [it, inserted] = first_line_of_id.try_emplace(c->id, line_number);
    if (!inserted) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": duplicate id \"", c->id, "\" (first on line ", it->second, ")"));
    }
    cases.push_back(*std::move(c));
  }
  return cases;
}

}  // namespace

absl::StatusOr<std::vector<EvalCase>> ParseManifest(std::string_view text,
                                                    const std::filesystem::path& base_dir,
                                                    std::string_view source_name) {
  return ParseLines<EvalCase>(
      text, base_dir, source_name,
      [](const ManifestLine& line, int line_number) -> absl::StatusOr<EvalCase> {
        EvalCase c;
        c.line = line_number;
        RIGLESS_ASSIGN_OR_RETURN(c.id, line.Required("id"));
        RIGLESS_ASSIGN_OR_RETURN(c.group, line.Required("group"));
        RIGLESS_ASSIGN_OR_RETURN(c.source_rest, line.RequiredPath("source_rest"));
        RIGLESS_ASSIGN_OR_RETURN(c.source_posed, line.RequiredPath("source_posed"));
        RIGLESS_ASSIGN_OR_RETURN(c.target_rest, line.RequiredPath("target_rest"));
        RIGLESS_ASSIGN_OR_RETURN(c.target_posed, line.RequiredPath("target_posed"));
        RIGLESS_ASSIGN_OR_RETURN(c.source_parts, line.OptionalPath("source_parts"));
        RIGLESS_ASSIGN_OR_RETURN(c.target_parts, line.OptionalPath("target_parts"));
        c.meta_json = line.Meta();
        return c;
      });
}

absl::StatusOr<std::vector<SequenceCase>> ParseSequenceManifest(
    std::string_view text, const std::filesystem::path& base_dir, std::string_view source_name) {
  return ParseLines<SequenceCase>(
      text, base_dir, source_name,
      [](const ManifestLine& line, int line_number) -> absl::StatusOr<SequenceCase> {
        SequenceCase c;
        c.line = line_number;
        RIGLESS_ASSIGN_OR_RETURN(c.id, line.Required("id"));
        RIGLESS_ASSIGN_OR_RETURN(c.group, line.Required("group"));
        RIGLESS_ASSIGN_OR_RETURN(c.source_rest, line.RequiredPath("source_rest"));
        RIGLESS_ASSIGN_OR_RETURN(c.target_rest, line.RequiredPath("target_rest"));
        RIGLESS_ASSIGN_OR_RETURN(c.source_frames, line.RequiredPath("source_frames"));
        RIGLESS_ASSIGN_OR_RETURN(c.target_frames, line.RequiredPath("target_frames"));
        RIGLESS_ASSIGN_OR_RETURN(c.frames, line.RequiredInt("frames", kMinSequenceFrames));
        RIGLESS_ASSIGN_OR_RETURN(c.fps, line.OptionalPositive("fps"));
        RIGLESS_ASSIGN_OR_RETURN(c.source_parts, line.OptionalPath("source_parts"));
        RIGLESS_ASSIGN_OR_RETURN(c.target_parts, line.OptionalPath("target_parts"));
        c.meta_json = line.Meta();
        return c;
      });
}

std::filesystem::path SequenceFramePath(const std::filesystem::path& folder, int frame) {
  return folder / absl::StrFormat("frame_%04d.obj", frame);
}

EvalCase SequenceFrameCase(const SequenceCase& sequence, int frame) {
  EvalCase c;
  c.id = absl::StrFormat("%s/frame_%04d", sequence.id, frame);
  c.group = sequence.group;
  c.source_rest = sequence.source_rest;
  c.source_posed = SequenceFramePath(sequence.source_frames, frame);
  c.target_rest = sequence.target_rest;
  c.target_posed = SequenceFramePath(sequence.target_frames, frame);
  c.source_parts = sequence.source_parts;
  c.target_parts = sequence.target_parts;
  c.meta_json = sequence.meta_json;
  c.line = sequence.line;
  return c;
}

absl::StatusOr<std::vector<SequenceCase>> ReadSequenceManifest(
    const std::filesystem::path& manifest) {
  absl::StatusOr<std::string> text = ReadText(manifest, "manifest");
  if (!text.ok()) return text.status();
  absl::StatusOr<std::vector<SequenceCase>> cases =
      ParseSequenceManifest(*text, manifest.parent_path(), manifest.string());
  if (cases.ok() && cases->empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("manifest ", manifest.string(), " has no cases"));
  }
  return cases;
}

absl::StatusOr<std::vector<EvalCase>> ReadManifest(const std::filesystem::path& manifest) {
  absl::StatusOr<std::string> text = ReadText(manifest, "manifest");
  if (!text.ok()) return text.status();
  absl::StatusOr<std::vector<EvalCase>> cases =
      ParseManifest(*text, manifest.parent_path(), manifest.string());
  if (cases.ok() && cases->empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("manifest ", manifest.string(), " has no cases"));
  }
  return cases;
}

absl::StatusOr<std::vector<int32_t>> ReadPartsFile(const std::filesystem::path& path,
                                                   int expected_count) {
  absl::StatusOr<std::string> text = ReadText(path, "parts file");
  if (!text.ok()) return text.status();
  std::vector<int32_t> ids;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(*text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty()) continue;
    int32_t id = -1;
    const auto [end, error] = std::from_chars(line.data(), line.data() + line.size(), id);
    if (error != std::errc() || end != line.data() + line.size() || id < 0) {
      return absl::InvalidArgumentError(absl::StrCat(path.string(), ":", line_number, ": \"", line,
                                                     "\" is not a part id (integer >= 0)"));
    }
    ids.push_back(id);
  }
  if (expected_count >= 0 && static_cast<int>(ids.size()) != expected_count) {
    return absl::InvalidArgumentError(absl::StrCat("parts file ", path.string(), " has ",
                                                   ids.size(), " ids, its mesh has ",
                                                   expected_count, " vertices"));
  }
  return ids;
}

}  // namespace rigless
