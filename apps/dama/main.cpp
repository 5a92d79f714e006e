// dama: the command-line tool. Global options, error reporting and exit codes live here;
// each subcommand is one cmd_<name>.cpp file.
#include <ATen/Parallel.h>

#include <algorithm>
#include <iostream>
#include <thread>

#include "command.h"
#include "dama/core/error.h"
#include "dama/core/log.h"

namespace dama::cli {

std::vector<Command>& registry() {
  static std::vector<Command> commands;
  return commands;
}

}  // namespace dama::cli

int main(int argc, char** argv) {
  CLI::App app{"dama: layered, body-anchored 2D Gaussian avatars (DAMA)"};
  app.require_subcommand(1);
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  bool quiet = false;
  bool verbose = false;
  app.add_option("--threads", threads, "worker threads (default: all cores)")
      ->check(CLI::PositiveNumber);
  app.add_flag("-q,--quiet", quiet, "print nothing but errors");
  app.add_flag("-v,--verbose", verbose, "print more detail");
  app.set_version_flag("--version", "dama 0.1.0");

  auto commands = dama::cli::registry();
  std::sort(commands.begin(), commands.end(),
            [](const auto& a, const auto& b) { return a.name < b.name; });
  for (const auto& command : commands) {
    CLI::App* sub = app.add_subcommand(command.name, command.summary);
    command.setup(*sub);
  }
  app.parse_complete_callback([&] {
    dama::set_log_level(quiet     ? dama::LogLevel::kQuiet
                        : verbose ? dama::LogLevel::kVerbose
                                  : dama::LogLevel::kInfo);
    at::set_num_threads(threads);
  });

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  } catch (const dama::Error& e) {
    std::cerr << "dama: error: " << e.what() << '\n';
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "dama: internal error: " << e.what() << '\n';
    return 1;
  }
  return 0;
}
