#include <gtest/gtest.h>

#include <fstream>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/progress.h"
#include "dama/core/rng.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace dama;

TEST(Error, MessageNamesSource) {
  const Error e("scene.json", "missing field 'cameras'");
  EXPECT_STREQ(e.what(), "scene.json: missing field 'cameras'");
  EXPECT_EQ(e.source(), "scene.json");
  EXPECT_EQ(e.detail(), "missing field 'cameras'");
}

TEST(AtomicWrite, WritesAndReplaces) {
  test::TempDir dir;
  const fs::path p = dir / "sub/out.txt";
  write_file_atomic(p, "first");
  EXPECT_EQ(read_file(p), "first");
  write_file_atomic(p, "second");
  EXPECT_EQ(read_file(p), "second");
  int files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(p.parent_path())) ++files;
  EXPECT_EQ(files, 1) << "temporary files left behind";
}

TEST(AtomicWrite, FailedWriterKeepsOldFile) {
  test::TempDir dir;
  const fs::path p = dir / "out.txt";
  write_file_atomic(p, "keep me");
  EXPECT_THROW(write_atomic(p,
                            [](const fs::path& tmp) {
                              std::ofstream(tmp) << "half";
                              throw std::runtime_error("interrupted");
                            }),
               std::runtime_error);
  EXPECT_EQ(read_file(p), "keep me");
  int files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir.path())) ++files;
  EXPECT_EQ(files, 1);
}

TEST(ReadFile, MissingFileNamed) {
  EXPECT_DAMA_ERROR(read_file("/nonexistent/dama.bin"), "/nonexistent/dama.bin");
}

TEST(Json, ParseErrorNamesFile) {
  test::TempDir dir;
  const fs::path p = dir / "bad.json";
  test::write_bytes(p, "{ \"a\": ");
  EXPECT_DAMA_ERROR(read_json(p), "bad.json");
}

TEST(Json, GetReportsMissingAndMistyped) {
  const Json j = Json::parse(R"({"n": 3, "s": "x"})");
  EXPECT_EQ(json_get<int>(j, "n", "cfg"), 3);
  EXPECT_EQ(json_get_or<int>(j, "m", 7, "cfg"), 7);
  EXPECT_DAMA_ERROR(json_get<int>(j, "m", "cfg"), "missing field 'm'");
  EXPECT_DAMA_ERROR(json_get<int>(j, "s", "cfg"), "wrong type");
}

TEST(Json, RoundTrip) {
  test::TempDir dir;
  const Json j = {{"version", 1}, {"labels", {"background", "skin"}}};
  write_json(dir / "a.json", j);
  EXPECT_EQ(read_json(dir / "a.json"), j);
}

TEST(Progress, LineHasStageCountsRateEtaAndValues) {
  const std::string line = ProgressBar::format_line("stage1", 50, 200, 10.0, {{"loss", 0.125}});
  EXPECT_NE(line.find("stage1 50/200 (25%)"), std::string::npos) << line;
  EXPECT_NE(line.find("5.00 it/s"), std::string::npos) << line;
  EXPECT_NE(line.find("ETA 00:30"), std::string::npos) << line;
  EXPECT_NE(line.find("loss=0.125"), std::string::npos) << line;
}

TEST(Rng, SameSeedSameStreamDerivedDiffers) {
  Rng a(42), b(42);
  EXPECT_EQ(a.integer(0, 1 << 30), b.integer(0, 1 << 30));
  Rng c = Rng(42).derive(1), d = Rng(42).derive(2);
  EXPECT_NE(c.integer(0, 1 << 30), d.integer(0, 1 << 30));
}
