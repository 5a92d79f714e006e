#pragma once
// Subcommands register themselves: each apps/dama/cmd_<name>.cpp defines one
// `static const dama::cli::Registration reg("<name>", "<summary>", setup);`
// and `setup` adds its options and its callback to the CLI11 subcommand.
#include <CLI/CLI.hpp>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

namespace dama::cli {

using Setup = std::function<void(CLI::App& subcommand)>;

struct Command {
  std::string name;
  std::string summary;
  Setup setup;
};

std::vector<Command>& registry();

struct Registration {
  Registration(std::string name, std::string summary, Setup setup) {
    registry().push_back({std::move(name), std::move(summary), std::move(setup)});
  }
};

// A finite number in [lo, hi]: CLI::Range lets NaN through (every comparison with it is false).
inline CLI::Validator finite_in(double lo, double hi) {
  const std::string range =
      "[" + CLI::detail::to_string(lo) + " - " + CLI::detail::to_string(hi) + "]";
  return CLI::Validator(
      [lo, hi, range](std::string& text) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(text, v)) return "not a number: " + text;
        if (!std::isfinite(v) || v < lo || v > hi) return "value " + text + " not in " + range;
        return {};
      },
      range);
}

// --device into `device` (default auto); `what` says what runs there. Each command resolves it
// (render::select_device) before its work, so that a device it cannot use is refused first.
inline void add_device_option(CLI::App& cmd, std::string& device, const std::string& what) {
  device = "auto";
  cmd.add_option("--device", device,
                 "cpu | cuda | cuda:N | auto (default: the first CUDA device where this build and "
                 "libtorch can use one, else the CPU): " +
                     what);
}

}  // namespace dama::cli
