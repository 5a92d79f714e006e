// dama: the command-line tool. Global options, error reporting and exit codes live here;
// each subcommand is one cmd_<name>.cpp file.
#include <ATen/Parallel.h>
#include <c10/util/Exception.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>
#include <thread>

#include "command.h"
#include "dama/core/allocator.h"
#include "dama/core/error.h"
#include "dama/core/log.h"

namespace dama::cli {

std::vector<Command>& registry() {
  static std::vector<Command> commands;
  return commands;
}

}  // namespace dama::cli

namespace {

// dama's errors are one printable line (CLI11's may span several): newlines become spaces, other
// control characters and bytes that are not UTF-8 (a corrupt file's content quoted by a parser)
// become \xNN.
std::string one_line(const std::string& message) {
  std::string out;
  const auto byte = [&](std::size_t i) { return static_cast<unsigned char>(message[i]); };
  for (std::size_t i = 0; i < message.size();) {
    const unsigned char c = byte(i);
    const std::size_t length = c < 0x80         ? 1
                               : (c >> 5) == 6  ? 2
                               : (c >> 4) == 14 ? 3
                               : (c >> 3) == 30 ? 4
                                                : 0;
    bool valid = length > 0 && i + length <= message.size();
    for (std::size_t k = 1; valid && k < length; ++k) valid = (byte(i + k) >> 6) == 2;
    if (c == '\n' || c == '\r' || c == '\t') {
      out += ' ';
    } else if (!valid || c < 0x20 || c == 0x7f) {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", c);
      out += hex;
      i += 1;
      continue;
    } else {
      out.append(message, i, length);
    }
    i += length;
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  dama::retain_freed_memory();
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
    std::cerr << "dama: error: " << one_line(e.what()) << '\n';
    return 2;
  } catch (const std::filesystem::filesystem_error& e) {
    // A path the user named cannot be created or read (a file where a folder must go, no
    // permission): bad input, named by its path.
    std::cerr << "dama: error: " << one_line(e.path1().string() + ": " + e.code().message())
              << '\n';
    return 2;
  } catch (const c10::Error& e) {  // without libtorch's backtrace
    std::cerr << "dama: internal error: " << one_line(e.what_without_backtrace()) << '\n';
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "dama: internal error: " << one_line(e.what()) << '\n';
    return 1;
  }
  return 0;
}
