#pragma once
// Subcommands register themselves: each apps/dama/cmd_<name>.cpp defines one
// `static const dama::cli::Registration reg("<name>", "<summary>", setup);`
// and `setup` adds its options and its callback to the CLI11 subcommand.
#include <CLI/CLI.hpp>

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

}  // namespace dama::cli
