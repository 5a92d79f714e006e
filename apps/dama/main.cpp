// dama: the command-line tool. Global options, error reporting and exit codes live here;
// each subcommand is one cmd_<name>.cpp file.
#include <ATen/Parallel.h>
#include <c10/util/Exception.h>

#include <algorithm>
#include <iostream>
#include <string>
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

namespace {

// CLI11's messages may span lines; dama's errors are one line.
std::string one_line(std::string message) {
  std::replace(message.begin(), message.end(), '\n', ' ');
  while (!message.empty() && message.back() == ' ') message.pop_back();
  return message;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"dama: layered, body-anchored 2D Gaussian avatars (DAMA)"};
  app.require_subcommand(1);
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  bool quiet = false;
  bool verbose = false;
  app.add_option("--threads", threads, "worker threads (default: all cores)")
      ->check(CLI::Range(1, 1024));
  app.add_flag("-q,--quiet", quiet, "print nothing but errors");
  app.add_flag("-v,--verbose", verbose, "print more detail");
  app.set_version_flag("--version", "dama 0.1.0");

  auto commands = dama::cli::registry();
  std::sort(commands.begin(), commands.end(),
            [](const auto& a, const auto& b) { return a.name < b.name; });
  for (const auto& command : commands) {
    CLI::App* sub = app.add_subcommand(command.name, command.summary);
    sub->fallthrough();  // the global options are accepted after the subcommand too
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
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    const auto rest = app.remaining();
    if (app.get_subcommands().empty() && !rest.empty() && rest.front().rfind('-', 0) != 0) {
      std::cerr << "dama: error: unknown subcommand '" << rest.front()
                << "' (dama --help lists them)\n";
      return 2;
    }
    std::cerr << "dama: error: " << one_line(e.what()) << '\n';
    return 2;
  } catch (const dama::Error& e) {
    std::cerr << "dama: error: " << e.what() << '\n';
    return 2;
  } catch (const c10::Error& e) {  // without libtorch's backtrace
    std::cerr << "dama: internal error: " << one_line(e.what_without_backtrace()) << '\n';
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "dama: internal error: " << e.what() << '\n';
    return 1;
  }
  return 0;
}
