#include "core/base/read_file.h"

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"

namespace rigless {

absl::StatusOr<std::string> ReadFileBytes(const std::filesystem::path& path,
                                          std::string_view what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(
        absl::StrCat("cannot read ", std::string(what), " '", path.string(), "'"));
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) {
    return absl::InternalError(
        absl::StrCat("reading ", std::string(what), " '", path.string(), "' failed"));
  }
  return buffer.str();
}

}  // namespace rigless
