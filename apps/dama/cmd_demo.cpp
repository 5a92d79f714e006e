// dama demo: synthesise the default subject, reconstruct it (fast preset), evaluate it against
// the ground truth and write a self-contained report.html. Each step is skipped when its output
// is already complete, so an interrupted demo continues where it stopped.
#include <cstdio>
#include <filesystem>
#include <memory>

#include "command.h"
#include "dama/avatar/layered_avatar.h"
#include "dama/core/clock.h"
#include "dama/core/json.h"
#include "dama/core/log.h"
#include "dama/eval/evaluate.h"
#include "dama/eval/report.h"
#include "dama/recon/reconstruct.h"
#include "dama/synth/subject.h"
#include "dama/synth/synthesize.h"

namespace fs = std::filesystem;

namespace {

struct Args {
  std::string out = "dama_demo";
  std::string preset = "fast";
  int subject = 0;
  int res = 256;
};

void synthesise_data(const Args& a, const fs::path& data) {
  if (fs::exists(data / "synth.json")) {
    dama::log_info("demo: reusing the dataset in ", data);
    return;
  }
  dama::synth::SynthOptions s;
  s.subject = a.subject;
  s.resolution = a.res;
  s.overwrite = true;  // a folder without synth.json is an unfinished one
  dama::synth::synthesize(s, data);
}

void reconstruct_avatar(const Args& a, const fs::path& data, const fs::path& avatar) {
  if (fs::exists(avatar / "summary.json")) {
    dama::log_info("demo: reusing the avatar in ", avatar);
    return;
  }
  dama::recon::ReconstructOptions o;
  o.data = data;
  o.out = avatar;
  o.config = dama::recon::preset_config(a.preset);
  o.resume = fs::exists(avatar / "config.json");
  dama::recon::reconstruct(o);
}

std::vector<dama::eval::ReportView> report_views(const fs::path& data, const fs::path& avatar_dir,
                                                 const fs::path& renders,
                                                 const dama::avatar::LayeredAvatar& avatar) {
  std::vector<dama::eval::ReportView> views;
  for (const std::string name : {"test_000", "test_004", "test_008"}) {
    if (!fs::exists(data / "images" / (name + ".png"))) continue;
    dama::eval::ReportView v;
    v.name = name;
    v.truth_rgb = data / "images" / (name + ".png");
    v.truth_mask = data / "masks" / (name + ".png");
    v.rgb = renders / (name + "_rgb.png");
    v.labels = renders / (name + "_labels.png");
    if (views.empty()) {
      for (const auto& layer : avatar.layers) {
        const fs::path png = avatar_dir / "renders" / (name + "_" + layer.name + ".png");
        if (fs::exists(png)) v.layers.emplace_back(layer.name, png);
      }
    }
    views.push_back(v);
  }
  return views;
}

void run(const Args& a) {
  const auto start = dama::Clock::now();
  const fs::path out = a.out, data = out / "data", avatar_dir = out / "avatar",
                 renders = out / "eval_renders";
  synthesise_data(a, data);
  reconstruct_avatar(a, data, avatar_dir);
  const dama::avatar::LayeredAvatar avatar = dama::avatar::load_avatar(avatar_dir);
  dama::eval::EvalOptions eo;
  eo.renders_dir = renders.string();
  eo.offset_histogram_png = (out / "offset_error.png").string();
  const dama::eval::EvalResult metrics = dama::eval::evaluate(avatar, data, eo);
  dama::write_json(out / "metrics.json", dama::eval::to_json(metrics));

  dama::eval::ReportContent report;
  report.title = "dama demo: subject " + std::to_string(a.subject) + ", preset " + a.preset;
  report.subject = dama::synth::make_subject(a.subject).describe();
  report.views = report_views(data, avatar_dir, renders, avatar);
  report.metrics = metrics;
  const dama::Json summary = dama::read_json(avatar_dir / "summary.json");
  for (const auto& [stage, s] : summary.at("stage_seconds").items())
    report.stage_seconds[stage] = s.get<double>();
  dama::eval::write_report(out / "report.html", report);

  std::fputs(dama::eval::to_markdown(metrics).c_str(), stdout);
  std::printf("\ndataset   %s\navatar    %s\nmetrics   %s\nreport    %s\n(%.0f s)\n", data.c_str(),
              avatar_dir.c_str(), (out / "metrics.json").c_str(), (out / "report.html").c_str(),
              dama::seconds_since(start));
}

void setup(CLI::App& cmd) {
  auto a = std::make_shared<Args>();
  cmd.add_option("--out", a->out, "output directory (default dama_demo)");
  cmd.add_option("--subject", a->subject, "synthetic subject (default 0; see dama synth --list)");
  cmd.add_option("--res", a->res, "image resolution (default 256)");
  cmd.add_option("--preset", a->preset, "reconstruction preset (default fast)");
  cmd.callback([a] { run(*a); });
}

const dama::cli::Registration reg(
    "demo", "synthesise a subject, reconstruct, evaluate and write report.html", setup);

}  // namespace
