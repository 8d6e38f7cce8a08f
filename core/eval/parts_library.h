// Labelled rest meshes (characters with ground-truth parts) and nearest-vertex part
// labelling against them: the no-learning "nn-parts" baseline of docs/evaluation.md,
// and where the oracle finds the ground-truth parts of a rest mesh whose case names none.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/eval/manifest.h"
#include "core/geometry/mesh.h"
#include "core/geometry/triangle_grid.h"

namespace rigless {

// The character a rest mesh file belongs to: its file stem without a proportions-variant
// suffix "__v<digits>" ("meshes/kaykit__Knight__v1.obj" -> "kaykit__Knight").
std::string CharacterKey(const std::filesystem::path& rest_mesh);

// The part family of a group: its last '/' component, with "quadruped" read as
// "animal" ("same-skeleton/quadruped" -> "animal", "proportions/humanoid" ->
// "humanoid", "same-skeleton/fish" -> "fish"). Part ids mean the same within a family.
std::string PartFamily(std::string_view group);

struct LibraryCharacter {
  std::filesystem::path rest_mesh;  // the file, as the manifest resolves it
  std::string character;            // CharacterKey(rest_mesh)
  std::string family;               // PartFamily of the groups it appears in
  Mesh mesh;                        // asset units
  std::vector<int32_t> parts;       // N: ground-truth part id per vertex
};

// Every distinct rest mesh of `manifest` for which its case gives a parts file (source
// and target alike), read once each, in order of first appearance. Errors: those of
// ReadManifest, ReadMesh and ReadPartsFile (naming the file); InvalidArgument when a rest
// mesh appears in groups of two families (names both) or the manifest has no labelled
// rest mesh at all.
absl::StatusOr<std::vector<LibraryCharacter>> ReadPartsLibrary(
    const std::filesystem::path& manifest);

// The library character whose rest mesh has exactly the vertices of `rest` (same count
// and every coordinate equal), or nullptr.
const LibraryCharacter* FindIdenticalMesh(absl::Span<const LibraryCharacter> library,
                                          const Vertices& rest);

// Nearest-vertex part voting (docs/evaluation.md, nn-parts). Every mesh is compared in its
// height-normalised frame (core/preprocess/normalize.h: bounding-box centre at the origin,
// Y extent 1). The specification's frame (height 1, lowest point 0, X/Z box centre 0)
// differs from it by the same shift of +0.5 in Y for every mesh, so nearest neighbours
// are the same. Immutable after Create; Label may run from many threads at once.
class NearestPartsLabeler {
 public:
  // Indexes every character's normalised vertices in a grid (TriangleGrid over one
  // point-like triangle per vertex: exact nearest vertex, ties to the lower index).
  // Errors: InvalidArgument if a character's mesh cannot be normalised (names it) or its
  // parts differ in length from its vertices.
  static absl::StatusOr<NearestPartsLabeler> Create(std::vector<LibraryCharacter> library);

  // Per vertex of `rest` (N×3, any units): the part that most library characters of
  // `family` give it, each character voting once with the part of its vertex nearest to
  // the query vertex; ties go to the lower part id. Characters whose CharacterKey is
  // `leave_out` (the query's own character, its proportions variants included) do not
  // vote. Errors: InvalidArgument if `rest` cannot be normalised, or no character of
  // the family is left to vote (names the family and the character left out).
  absl::StatusOr<std::vector<int32_t>> Label(const Vertices& rest, std::string_view family,
                                             std::string_view leave_out) const;

  absl::Span<const LibraryCharacter> characters() const { return library_; }

 private:
  NearestPartsLabeler() = default;

  std::vector<LibraryCharacter> library_;
  std::vector<std::unique_ptr<TriangleGrid>> grids_;  // one per character, normalised frame
};

}  // namespace rigless
