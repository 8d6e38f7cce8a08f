// Reading a whole small file (weights, certificates, tokens, manifests) into memory.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"

namespace rigless {

// The file's bytes. Errors: NotFound("cannot read <what> '<path>'") if it cannot be opened;
// Internal if reading fails part-way. `what` names the file for the user ("TLS key").
absl::StatusOr<std::string> ReadFileBytes(const std::filesystem::path& path, std::string_view what);

}  // namespace rigless
