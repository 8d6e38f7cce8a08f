// The command-line conventions every rigless binary shares, on CLI11 (Debian's
// libcli11-dev): flags and subcommands are declared on a CLI::App, defaults are shown from
// the options struct a flag fills, ranges and units are checked by CLI11 before any work,
// and a flag that names RIGLESS_* falls back to that environment variable.
//
// Exit codes: 0 success (and --help, --version); 1 the work failed; 2 a usage or input
// error, found before or without doing the work.
#pragma once

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"

namespace rigless::cli {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailed = 1;
inline constexpr int kExitUsage = 2;

// Parses argv into `app`. Returns nullopt when the program should go on, else the code to
// exit with: 0 after printing --help or --version, kExitUsage after printing CLI11's
// message and a hint to --help on stderr.
std::optional<int> Parse(CLI::App& app, int argc, const char* const* argv);

// `args` (without the program name) in the order CLI11's vector parse reads them (reversed),
// with `--name=` (an empty value) as `--name ""`: CLI11 would otherwise take the next argument
// as the value (`--metrics-listen= --threads=2` would listen on "--threads=2").
std::vector<std::string> ForParse(const std::vector<std::string>& args);

// The exit code of a command's result, after printing "program: message" on stderr when it
// failed: kExitUsage for InvalidArgument, NotFound and FailedPrecondition (input the user
// can fix), kExitFailed for everything else.
int Finish(std::string_view program, const absl::Status& status);

// RIGLESS_ + the flag name in upper case with '-' as '_' ("max-streams" → RIGLESS_MAX_STREAMS).
std::string EnvName(std::string_view flag);

// `--name SECONDS` (a decimal number in [0, max_seconds]) into a millisecond field; the
// default shown is the field's value when this is called.
CLI::Option* AddSeconds(CLI::App& app, const std::string& name, std::chrono::milliseconds* field,
                        const std::string& help, double max_seconds = 86400);

// `--name MIB` (a whole number of MiB in [1, max_mib]) into a byte count; the default shown
// is the field's value when this is called.
template <typename Bytes>
CLI::Option* AddMebibytes(CLI::App& app, const std::string& name, Bytes* field,
                          const std::string& help, uint64_t max_mib) {
  return app
      .add_option_function<uint64_t>(
          name, [field](uint64_t mib) { *field = static_cast<Bytes>(mib << 20); }, help)
      ->default_str(std::to_string(static_cast<uint64_t>(*field) >> 20))
      ->check(CLI::Range(uint64_t{1}, max_mib))
      ->type_name("MIB");
}

}  // namespace rigless::cli
