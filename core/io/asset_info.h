// What a file holds, in words, for `rigless info FILE`: meshes and their primitives (vertex
// and face counts, UV sets, normals, material), materials, the skeleton, and the clips with
// their frame counts and rates. Any format rigless reads: characters (glTF, FBX, COLLADA,
// .x, ... through assimp), plain meshes (OBJ, PLY, OFF, STL) and BVH motion capture.
#pragma once

#include <filesystem>
#include <string>

#include "absl/status/statusor.h"

namespace rigless {

// A multi-line description of `path`. Errors: NotFound if it does not exist;
// InvalidArgument if no reader of rigless can read it (the reader's message included).
absl::StatusOr<std::string> DescribeAssetFile(const std::filesystem::path& path);

}  // namespace rigless
