// The command line's own contract: global options before or after the subcommand, and every
// usage error as one line `dama: error: ...` with exit status 2.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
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
  // Not-a-number and negative values where a finite amount is meant.
  expect_one_line_error(run("mesh --avatar a --out o --inflate-mm nan"), "--inflate-mm");
  expect_one_line_error(run("animate --avatar a --motion m.npz --out o --fps -30"), "--fps");
  expect_one_line_error(run("animate --avatar a --motion m.npz --out o --fov nan"), "--fov");
  expect_one_line_error(run("montage --scale nan --out m.png a.png"), "--scale");
  expect_one_line_error(run("transfer --from a --layer upper --to b --out c --gap-mm inf"),
                        "--gap-mm");
}

TEST(Cli, HelpAndVersionExitZero) {
  const auto help = run("info --help");
  EXPECT_EQ(help.status, 0);
  EXPECT_NE(help.output.find("info"), std::string::npos);
  const auto version = run("--version");
  EXPECT_EQ(version.status, 0);
  EXPECT_NE(version.output.find("dama"), std::string::npos);
}

// A reconstruction refused for bad input writes nothing, so the corrected command can run.
TEST(Cli, ARefusedReconstructionLeavesNoOutput) {
  const dama::test::TempDir dir("dama_cli_recon");
  const fs::path data = dir / "data", out = dir / "avatar";
  ASSERT_EQ(run("--quiet synth --subject 0 --res 32 --train-views 2 --test-views 1 --samples 200 "
                "--out " +
                data.string())
                .status,
            0);
  const fs::path image = data / "images" / "train_000.png";
  ASSERT_TRUE(fs::exists(image));
  {  // Truncated: the header (checked when the dataset is read) is intact, the pixels are not.
    std::ifstream in(image, std::ios::binary);
    const std::string bytes{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
    dama::test::write_bytes(image, bytes.substr(0, bytes.size() / 2));
  }
  expect_one_line_error(run("reconstruct --data " + data.string() + " --out " + out.string()),
                        "train_000.png");
  EXPECT_FALSE(fs::exists(out / "config.json"));
  expect_one_line_error(run("reconstruct --data " + data.string() + " --out " + data.string()),
                        "inside it");
  expect_one_line_error(
      run("reconstruct --data " + data.string() + " --out " + (data / "avatar").string()),
      "inside it");
  EXPECT_FALSE(fs::exists(data / "config.json"));
  EXPECT_FALSE(fs::exists(data / "avatar"));
}
