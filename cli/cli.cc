#include "cli/cli.h"

#include <algorithm>
#include <cstdio>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"

namespace rigless::cli {

std::vector<std::string> ForParse(const std::vector<std::string>& args) {
  std::vector<std::string> out;
  out.reserve(args.size() + 1);
  for (auto it = args.rbegin(); it != args.rend(); ++it) {
    const std::string& a = *it;
    if (a.size() > 3 && a.compare(0, 2, "--") == 0 && a.back() == '=' &&
        a.find('=') == a.size() - 1) {
      out.emplace_back();
      out.push_back(a.substr(0, a.size() - 1));
    } else {
      out.push_back(a);
    }
  }
  return out;
}

std::optional<int> Parse(CLI::App& app, int argc, const char* const* argv) {
  try {
    // As CLI11's own argv parse: the program's name when the app has none.
    if (argc > 0 && app.get_name().empty()) app.name(argv[0]);
    std::vector<std::string> args =
        ForParse(std::vector<std::string>(argv + std::min(argc, 1), argv + argc));
    app.parse(args);
  } catch (const CLI::CallForHelp&) {
    std::fputs(app.help().c_str(), stdout);
    return kExitOk;
  } catch (const CLI::CallForAllHelp&) {
    std::fputs(app.help("", CLI::AppFormatMode::All).c_str(), stdout);
    return kExitOk;
  } catch (const CLI::CallForVersion&) {
    std::printf("%s\n", app.version().c_str());
    return kExitOk;
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "%s: %s (see --help)\n", argc > 0 ? argv[0] : "rigless", e.what());
    return kExitUsage;
  }
  return std::nullopt;
}

int Finish(std::string_view program, const absl::Status& status) {
  if (status.ok()) return kExitOk;
  std::fprintf(stderr, "%s: %s\n", std::string(program).c_str(),
               std::string(status.message()).c_str());
  const absl::StatusCode code = status.code();
  return code == absl::StatusCode::kInvalidArgument || code == absl::StatusCode::kNotFound ||
                 code == absl::StatusCode::kFailedPrecondition
             ? kExitUsage
             : kExitFailed;
}

std::string EnvName(std::string_view flag) {
  std::string name = "RIGLESS_" + absl::AsciiStrToUpper(std::string(flag));
  std::replace(name.begin(), name.end(), '-', '_');
  return name;
}

CLI::Option* AddSeconds(CLI::App& app, const std::string& name, std::chrono::milliseconds* field,
                        const std::string& help, double max_seconds) {
  return app
      .add_option_function<double>(
          name,
          [field](double seconds) {
            *field = std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000));
          },
          help)
      ->default_str(absl::StrCat(static_cast<double>(field->count()) / 1000))
      ->check(CLI::Range(0.0, max_seconds))
      ->type_name("SECONDS");
}

}  // namespace rigless::cli
