// The command line's own contract: global options before or after the subcommand, and every
// usage error as one line `dama: error: ...` with exit status 2.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "support/test_support.h"

namespace fs = std::filesystem;

namespace {

const std::string kDama = dama::test::dama_binary();

struct Outcome {
  int status;
  std::string output;  // stdout and stderr
};

Outcome run(const std::string& args) {
  const dama::test::TempDir dir("dama_cli");
  const fs::path log = dir / "out.txt";
  const int status = std::system((kDama + " " + args + " > " + log.string() + " 2>&1").c_str());
  std::ifstream in(log);
  std::stringstream ss;
  ss << in.rdbuf();
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, ss.str()};
}

void expect_one_line_error(const Outcome& o, const std::string& mentions) {
  EXPECT_EQ(o.status, 2) << o.output;
  EXPECT_EQ(o.output.rfind("dama: error: ", 0), 0u) << o.output;
  ASSERT_FALSE(o.output.empty());
  EXPECT_EQ(o.output.find('\n'), o.output.size() - 1) << "more than one line: " << o.output;
  EXPECT_NE(o.output.find(mentions), std::string::npos) << o.output;
  EXPECT_LT(o.output.size(), 200u) << o.output;
}

}  // namespace

TEST(Cli, GlobalOptionsAreAcceptedAfterTheSubcommand) {
  const auto missing = (fs::temp_directory_path() / "dama_no_such_dataset").string();
  for (const char* global : {"--quiet", "--verbose", "--threads 1", "-q"}) {
    const auto o = run("info " + missing + " " + std::string(global));
    expect_one_line_error(o, "dama_no_such_dataset");
    EXPECT_EQ(o.output.find("not expected"), std::string::npos) << global << ": " << o.output;
  }
  const auto o = run("--quiet info " + missing);
  expect_one_line_error(o, "dama_no_such_dataset");
}

TEST(Cli, UsageErrorsAreOneLine) {
  expect_one_line_error(run("--threads 0 info x"), "--threads");
  expect_one_line_error(run("info x --threads 0"), "--threads");
  expect_one_line_error(run("synth --seed abc --out x"), "--seed");
  expect_one_line_error(run("info x --no-such-option"), "--no-such-option");
  expect_one_line_error(run(""), "subcommand");
  expect_one_line_error(run("no-such-command"), "unknown subcommand 'no-such-command'");
  // Sizes that would reach the allocator are refused as options.
  expect_one_line_error(run("animate --avatar a --motion m.npz --out o --res 100000"), "--res");
  expect_one_line_error(run("animate --avatar a --motion m.npz --out o --fov 0"), "--fov");
  expect_one_line_error(run("transfer --from a --layer upper --to b --out c --res 100000"),
                        "--res");
  expect_one_line_error(run("montage --scale 1000 --out m.png a.png"), "--scale");
}

TEST(Cli, HelpAndVersionExitZero) {
  const auto help = run("info --help");
  EXPECT_EQ(help.status, 0);
  EXPECT_NE(help.output.find("info"), std::string::npos);
  const auto version = run("--version");
  EXPECT_EQ(version.status, 0);
  EXPECT_NE(version.output.find("dama"), std::string::npos);
}
