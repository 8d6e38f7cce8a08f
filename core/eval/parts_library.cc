#include "core/eval/parts_library.h"

#include <map>
#include <optional>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/io/mesh_io.h"
#include "core/preprocess/normalize.h"

namespace rigless {
namespace {

// One degenerate triangle (i, i, i) per vertex: TriangleGrid then answers the nearest
// vertex exactly.
Faces PointTriangles(int num_vertices) {
  Faces faces(num_vertices, 3);
  for (int i = 0; i < num_vertices; ++i) faces.row(i).setConstant(i);
  return faces;
}

}  // namespace

std::string CharacterKey(const std::filesystem::path& rest_mesh) {
  const std::string stem = rest_mesh.stem().string();
  const size_t at = stem.rfind("__v");
  if (at == std::string::npos || at + 3 == stem.size()) return stem;
  for (size_t i = at + 3; i < stem.size(); ++i) {
    if (!absl::ascii_isdigit(static_cast<unsigned char>(stem[i]))) return stem;
  }
  return stem.substr(0, at);
}

std::string PartFamily(std::string_view group) {
  const size_t slash = group.rfind('/');
  const std::string last(slash == std::string_view::npos ? group : group.substr(slash + 1));
  return last == "quadruped" ? "animal" : last;
}

absl::StatusOr<std::vector<LibraryCharacter>> ReadPartsLibrary(
    const std::filesystem::path& manifest) {
  RIGLESS_ASSIGN_OR_RETURN(const std::vector<EvalCase> cases, ReadManifest(manifest));
  std::vector<LibraryCharacter> library;
  std::map<std::filesystem::path, std::pair<size_t, std::string>> seen;  // index, group
  for (const EvalCase& c : cases) {
    for (const auto& [rest, parts] :
         {std::pair{&c.source_rest, &c.source_parts}, std::pair{&c.target_rest, &c.target_parts}}) {
      if (!parts->has_value()) continue;
      const std::string family = PartFamily(c.group);
      if (const auto it = seen.find(*rest); it != seen.end()) {
        if (library[it->second.first].family != family) {
          return absl::InvalidArgumentError(absl::StrCat(
              manifest.string(), ":", c.line, ": rest mesh ", rest->string(), " is in group ",
              c.group, " (family ", family, ") and in group ", it->second.second, " (family ",
              library[it->second.first].family, "): its part ids would mean two things"));
        }
        continue;
      }
      LibraryCharacter character;
      character.rest_mesh = *rest;
      character.character = CharacterKey(*rest);
      character.family = family;
      RIGLESS_ASSIGN_OR_RETURN(character.mesh, ReadMesh(*rest));
      RIGLESS_ASSIGN_OR_RETURN(character.parts,
                               ReadPartsFile(**parts, character.mesh.num_vertices()));
      seen.emplace(*rest, std::pair{library.size(), c.group});
      library.push_back(std::move(character));
    }
  }
  if (library.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "parts library ", manifest.string(), " has no rest mesh with a parts file (*_parts)"));
  }
  return library;
}

const LibraryCharacter* FindIdenticalMesh(absl::Span<const LibraryCharacter> library,
                                          const Vertices& rest) {
  for (const LibraryCharacter& c : library) {
    if (c.mesh.vertices.rows() == rest.rows() && c.mesh.vertices == rest) return &c;
  }
  return nullptr;
}

absl::StatusOr<NearestPartsLabeler> NearestPartsLabeler::Create(
    std::vector<LibraryCharacter> library) {
  NearestPartsLabeler labeler;
  for (const LibraryCharacter& c : library) {
    if (static_cast<int>(c.parts.size()) != c.mesh.num_vertices()) {
      return absl::InvalidArgumentError(absl::StrCat("library character ", c.rest_mesh.string(),
                                                     " has ", c.parts.size(), " part ids for ",
                                                     c.mesh.num_vertices(), " vertices"));
    }
    absl::StatusOr<Normalization> normalization = ComputeNormalization(c.mesh.vertices);
    if (!normalization.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("library character ", c.rest_mesh.string(),
                                                     ": ", normalization.status().message()));
    }
    labeler.grids_.push_back(std::make_unique<TriangleGrid>(
        Normalize(c.mesh.vertices, *normalization), PointTriangles(c.mesh.num_vertices()),
        std::span<const int32_t>()));
  }
  labeler.library_ = std::move(library);
  return labeler;
}

absl::StatusOr<std::vector<int32_t>> NearestPartsLabeler::Label(const Vertices& rest,
                                                                std::string_view family,
                                                                std::string_view leave_out) const {
  RIGLESS_ASSIGN_OR_RETURN(const Normalization normalization, ComputeNormalization(rest));
  const Vertices query = Normalize(rest, normalization);
  std::vector<size_t> voters;
  int num_parts = 0;
  for (size_t c = 0; c < library_.size(); ++c) {
    if (library_[c].family != family || library_[c].character == leave_out) continue;
    voters.push_back(c);
    for (const int32_t id : library_[c].parts) num_parts = std::max(num_parts, id + 1);
  }
  if (voters.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the parts library has no character of family \"", std::string(family),
                     "\" besides \"", std::string(leave_out), "\""));
  }
  const Eigen::Index n = query.rows();
  std::vector<int32_t> votes(static_cast<size_t>(n) * num_parts, 0);
  for (const size_t c : voters) {
    const std::vector<int32_t>& parts = library_[c].parts;
    for (Eigen::Index i = 0; i < n; ++i) {
      const ClosestPoint nearest = grids_[c]->Nearest(query.row(i).transpose());
      ++votes[static_cast<size_t>(i) * num_parts + parts[nearest.triangle]];
    }
  }
  std::vector<int32_t> labels(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const int32_t* row = &votes[static_cast<size_t>(i) * num_parts];
    int32_t best = 0;
    for (int p = 1; p < num_parts; ++p) {
      if (row[p] > row[best]) best = p;
    }
    labels[i] = best;
  }
  return labels;
}

}  // namespace rigless
