#include "core/eval/manifest.h"

#include <charconv>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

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

}  // namespace

absl::StatusOr<std::vector<EvalCase>> ParseManifest(std::string_view text,
                                                    const std::filesystem::path& base_dir,
                                                    std::string_view source_name_std) {
  // Debian's abseil has its own string_view type; convert once at the boundary.
  const absl::string_view source_name(source_name_std.data(), source_name_std.size());
  std::vector<EvalCase> cases;
  std::map<std::string, int, std::less<>> first_line_of_id;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(absl::string_view(text.data(), text.size()), '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty()) continue;
    const std::string where = absl::StrCat(source_name, ":", line_number);
    const Json object = Json::parse(line.begin(), line.end(), nullptr, /*allow_exceptions=*/false);
    if (object.is_discarded()) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": not valid JSON"));
    }
    if (!object.is_object()) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": expected a JSON object"));
    }
    const auto required = [&](const char* field) -> absl::StatusOr<std::string> {
      const auto it = object.find(field);
      if (it == object.end()) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, ": missing required field \"", field, "\""));
      }
      if (!it->is_string() || it->get_ref<const std::string&>().empty()) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, ": field \"", field, "\" must be a non-empty string"));
      }
      return it->get<std::string>();
    };
    const auto optional_path =
        [&](const char* field) -> absl::StatusOr<std::optional<std::filesystem::path>> {
      const auto it = object.find(field);
      if (it == object.end() || it->is_null()) return std::nullopt;
      if (!it->is_string() || it->get_ref<const std::string&>().empty()) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, ": field \"", field, "\" must be a non-empty string or absent"));
      }
      return Resolve(base_dir, it->get<std::string>());
    };

    EvalCase c;
    c.line = line_number;
    absl::StatusOr<std::string> value;
    for (const auto& [field, out] :
         {std::pair<const char*, std::string*>{"id", &c.id}, {"group", &c.group}}) {
      value = required(field);
      if (!value.ok()) return value.status();
      *out = *std::move(value);
    }
    for (const auto& [field, out] :
         {std::pair<const char*, std::filesystem::path*>{"source_rest", &c.source_rest},
          {"source_posed", &c.source_posed},
          {"target_rest", &c.target_rest},
          {"target_posed", &c.target_posed}}) {
      value = required(field);
      if (!value.ok()) return value.status();
      *out = Resolve(base_dir, *value);
    }
    for (const auto& [field, out] : {std::pair<const char*, std::optional<std::filesystem::path>*>{
                                         "source_parts", &c.source_parts},
                                     {"target_parts", &c.target_parts}}) {
      absl::StatusOr<std::optional<std::filesystem::path>> parts = optional_path(field);
      if (!parts.ok()) return parts.status();
      *out = *std::move(parts);
    }
    if (const auto meta = object.find("meta"); meta != object.end()) c.meta_json = meta->dump();

    const auto [it, inserted] = first_line_of_id.try_emplace(c.id, line_number);
    if (!inserted) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": duplicate id \"", c.id, "\" (first on line ", it->second, ")"));
    }
    cases.push_back(std::move(c));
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
