// main() of the regression tests (builds without RIGLESS_FUZZ): runs a fuzz target's
// LLVMFuzzerTestOneInput on a few built-in inputs (empty, single bytes) and on every file
// under the folders or files given on the command line (fuzz/regressions/<target>/:
// minimized inputs that once crashed or broke an invariant, see docs/fuzzing.md).
// A crash or a failed FUZZ_CHECK aborts, which fails the test; so does a missing path.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

namespace fs = std::filesystem;

void Run(const std::string& bytes, const std::string& what) {
  std::fprintf(stderr, "running %s (%zu bytes)\n", what.c_str(), bytes.size());
  // A copy in a buffer of its own size, so ASan sees reads past the end of the input.
  std::vector<uint8_t> copy(bytes.begin(), bytes.end());
  LLVMFuzzerTestOneInput(copy.empty() ? nullptr : copy.data(), copy.size());
}

}  // namespace

int main(int argc, char** argv) {
  int inputs = 0;
  Run("", "the empty input");
  ++inputs;
  for (int byte : {0x00, 0x01, 0x02, 0x03, 0x0a, 0x7f, 0xff}) {
    Run(std::string(1, static_cast<char>(byte)), "a single byte");
    ++inputs;
  }
  for (int a = 1; a < argc; ++a) {
    const fs::path root = argv[a];
    std::error_code ec;
    if (!fs::exists(root, ec)) {
      std::fprintf(stderr, "%s does not exist\n", root.c_str());
      return 1;
    }
    std::vector<fs::path> files;
    if (fs::is_directory(root, ec)) {
      for (const auto& entry : fs::recursive_directory_iterator(root)) {
        if (entry.is_regular_file()) files.push_back(entry.path());
      }
    } else {
      files.push_back(root);
    }
    std::sort(files.begin(), files.end());
    for (const fs::path& file : files) {
      if (file.filename() == "README.md") continue;
      std::ifstream in(file, std::ios::binary);
      const std::string bytes((std::istreambuf_iterator<char>(in)),
                              std::istreambuf_iterator<char>());
      if (!in.good() && !in.eof()) {
        std::fprintf(stderr, "cannot read %s\n", file.c_str());
        return 1;
      }
      Run(bytes, file.string());
      ++inputs;
    }
  }
  std::fprintf(stderr, "%d inputs ran without a crash or a failed check\n", inputs);
  return 0;
}
