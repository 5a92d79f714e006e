#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/log.h"
#include "dama/core/output_lock.h"
#include "dama/core/paths.h"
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

TEST(OutputLock, SecondWriterIsRefusedUntilTheFirstIsDone) {
  test::TempDir dir;
  const fs::path out = dir / "avatar";
  {
    const OutputLock first(out);
    EXPECT_TRUE(fs::exists(OutputLock::path_for(out)));
    EXPECT_DAMA_ERROR(OutputLock second(out), "another dama command");
    EXPECT_DAMA_ERROR(write_folder_atomic(out, false, [](const fs::path&) {}), "is writing");
    EXPECT_FALSE(fs::exists(out));
  }
  EXPECT_FALSE(fs::exists(OutputLock::path_for(out))) << "a released lock leaves no file";
  write_folder_atomic(out, false, [](const fs::path& tmp) { write_file_atomic(tmp / "a", "1"); });
  EXPECT_EQ(read_file(out / "a"), "1");
  EXPECT_EQ(OutputLock::path_for(dir / "avatar/"), OutputLock::path_for(out));
}

TEST(OutputLock, AWriterKilledWithSigkillLeavesNoStaleLock) {
  test::TempDir dir;
  const fs::path out = dir / "run";
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    const OutputLock held(out);
    const char c = 1;
    if (write(ready[1], &c, 1) != 1) _exit(1);
    pause();  // killed here, the lock still held
    _exit(0);
  }
  char c = 0;
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  EXPECT_DAMA_ERROR(OutputLock refused(out), std::to_string(child));  // names the holder
  kill(child, SIGKILL);
  waitpid(child, nullptr, 0);
  close(ready[0]);
  close(ready[1]);
  EXPECT_TRUE(fs::exists(OutputLock::path_for(out)));  // the file stays behind...
  EXPECT_NO_THROW(OutputLock taken(out));              // ...but does not lock anyone out
}

namespace {

// Names of the entries of `dir` (not recursive), sorted.
std::vector<std::string> entries(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

// A process id that is certainly not running: a child that has exited and been reaped.
pid_t dead_pid() {
  const pid_t child = fork();
  if (child == 0) _exit(0);
  waitpid(child, nullptr, 0);
  return child;
}

}  // namespace

TEST(AtomicWrite, AFolderWriterKilledMidWayLeavesTheOldFolderAndTheNextCleansUp) {
  test::TempDir dir;
  const fs::path out = dir / "data";
  write_folder_atomic(out, false, [](const fs::path& tmp) { write_file_atomic(tmp / "a", "old"); });
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    write_folder_atomic(out, true, [&](const fs::path& tmp) {
      write_file_atomic(tmp / "a", "new, half");
      const char c = 1;
      if (write(ready[1], &c, 1) != 1) _exit(1);
      pause();  // killed here, half way through the new folder
    });
    _exit(0);
  }
  char c = 0;
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  kill(child, SIGKILL);
  waitpid(child, nullptr, 0);
  close(ready[0]);
  close(ready[1]);
  EXPECT_EQ(read_file(out / "a"), "old");
  const std::string half = ".data.tmp." + std::to_string(child) + ".";
  const auto left_by_child = [&] {
    const auto names = entries(dir.path());
    return std::count_if(names.begin(), names.end(),
                         [&](const std::string& n) { return n.rfind(half, 0) == 0; });
  };
  EXPECT_EQ(left_by_child(), 1);  // what the killed writer left...
  write_folder_atomic(out, true, [](const fs::path& tmp) { write_file_atomic(tmp / "a", "new"); });
  EXPECT_EQ(read_file(out / "a"), "new");
  EXPECT_EQ(left_by_child(), 0);                                     // ...is gone
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"data"});  // no lock file either
  EXPECT_EQ(entries(out), std::vector<std::string>{"a"});
}

TEST(AtomicWrite, StaleTemporariesOfDeadWritersAreRemovedOthersKept) {
  test::TempDir dir;
  fs::create_directories(dir / "frames");
  const std::string dead = std::to_string(dead_pid()), alive = std::to_string(getppid());
  write_file_atomic(dir / "frames" / (".frame_00001.png.tmp." + dead + ".0"), "half");
  fs::create_directories(dir / (".splats.tmp." + dead + ".3") / "inner");
  write_file_atomic(dir / "frames" / (".frame_00002.png.tmp." + alive + ".0"), "being written");
  write_file_atomic(dir / "frames" / "frame_00000.png", "done");
  write_file_atomic(dir / "frames" / ".tmp.notes", "not a temporary of ours");
  remove_stale_temporaries_in(dir.path());
  EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"frames"});
  EXPECT_EQ(entries(dir / "frames"),
            (std::vector<std::string>{".frame_00002.png.tmp." + alive + ".0", ".tmp.notes",
                                      "frame_00000.png"}));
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

TEST(Progress, ResumedLoopRatesOnlyTheIterationsItRan) {
  const std::string line = ProgressBar::format_line("stage1", 150, 200, 10.0, {}, 100);
  EXPECT_NE(line.find("stage1 150/200 (75%)"), std::string::npos) << line;
  EXPECT_NE(line.find("5.00 it/s"), std::string::npos) << line;
  EXPECT_NE(line.find("ETA 00:10"), std::string::npos) << line;
}

TEST(Progress, ObserverSeesEveryUpdateAndCanStopTheLoop) {
  std::vector<std::string> seen;
  set_progress_observer(
      [&](const std::string& stage, long done, long total, const ProgressBar::Values& values) {
        seen.push_back(stage + " " + std::to_string(done) + "/" + std::to_string(total) + " " +
                       (values.empty() ? "" : values[0].first));
        if (done == 3) throw std::runtime_error("stop");
      });
  int iterations = 0;
  EXPECT_THROW(
      {
        ProgressBar bar("loop", 10);
        for (long i = 0; i < 10; ++i, ++iterations) bar.update(i + 1, {{"loss", 1.0}});
      },
      std::runtime_error);
  set_progress_observer({});
  EXPECT_EQ(iterations, 2);
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_EQ(seen[0], "loop 1/10 loss");
  EXPECT_EQ(seen[2], "loop 3/10 loss");
  ProgressBar("after", 2).update(1);  // no observer: nothing is called
  EXPECT_EQ(seen.size(), 3u);
}

TEST(Progress, ValuesAreReadOnlyWhereShownOrObserved) {
  const LogLevel saved = log_level();
  int reads = 0;
  auto read = [&]() -> ProgressBar::Values {
    ++reads;
    return {{"loss", 1.0}};
  };
  set_log_level(LogLevel::kWarn);  // --quiet: nothing drawn
  {
    ProgressBar bar("quiet", 100);
    for (long i = 0; i < 100; ++i) bar.update(i + 1, read);
  }
  EXPECT_EQ(reads, 1);  // the last iteration only
  set_log_level(LogLevel::kInfo);
  reads = 0;
  {
    // A line every hour at most: the values of the last iteration only.
    ProgressBar bar("drawn", 100, 3600.0);
    for (long i = 0; i < 100; ++i) bar.update(i + 1, read);
  }
  EXPECT_LE(reads, 2);
  EXPECT_GE(reads, 1);
  set_log_level(LogLevel::kWarn);
  std::vector<double> seen;
  set_progress_observer([&](const std::string&, long, long, const ProgressBar::Values& values) {
    seen.push_back(values.empty() ? -1.0 : values[0].second);
  });
  reads = 0;
  {
    ProgressBar bar("observed", 20);
    for (long i = 0; i < 20; ++i) bar.update(i + 1, read);
  }
  set_progress_observer({});
  set_log_level(saved);
  EXPECT_EQ(reads, 20);
  EXPECT_EQ(seen, std::vector<double>(20, 1.0));
}

TEST(Paths, InsideTheirFolderOnly) {
  test::TempDir dir;
  std::filesystem::create_directories(dir / "root" / "images");
  test::write_bytes(dir / "root" / "images" / "a.png", "x");
  test::write_bytes(dir / "outside.png", "y");
  const auto root = dir / "root";
  EXPECT_EQ(path_inside(root, "images/a.png", "f"), root / "images" / "a.png");
  EXPECT_EQ(path_inside(root, "images/not_yet.png", "f"), root / "images" / "not_yet.png");
  EXPECT_DAMA_ERROR(path_inside(root, "../outside.png", "cameras[0].image"), "cameras[0].image");
  EXPECT_DAMA_ERROR(path_inside(root, "images/../../outside.png", "f"), "without '..'");
  EXPECT_DAMA_ERROR(path_inside(root, (dir / "outside.png").string(), "f"), "relative");
  EXPECT_DAMA_ERROR(path_inside(root, "", "f"), "must be a path inside");
  std::filesystem::create_symlink(dir / "outside.png", root / "images" / "link.png");
  EXPECT_DAMA_ERROR(path_inside(root, "images/link.png", "f"), "symbolic link");
  std::filesystem::create_symlink(root / "images" / "a.png", root / "images" / "inner.png");
  EXPECT_NO_THROW(path_inside(root, "images/inner.png", "f"));
}

TEST(Rng, SameSeedSameStreamDerivedDiffers) {
  Rng a(42), b(42);
  EXPECT_EQ(a.integer(0, 1 << 30), b.integer(0, 1 << 30));
  Rng c = Rng(42).derive(1), d = Rng(42).derive(2);
  EXPECT_NE(c.integer(0, 1 << 30), d.integer(0, 1 << 30));
}
