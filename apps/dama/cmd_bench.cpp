// dama bench: synthesise subjects, reconstruct each with DAMA and its ablations, evaluate, and
// write Markdown tables shaped like the paper's. Finished runs are not redone (--rescore
// evaluates them again).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <sstream>

#include "command.h"
#include "dama/avatar/layered_avatar.h"
#include "dama/core/atomic_write.h"
#include "dama/core/clock.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/eval/evaluate.h"
#include "dama/recon/reconstruct.h"
#include "dama/synth/synthesize.h"

namespace fs = std::filesystem;

namespace {

struct Args {
  std::string subjects = "0-2";
  std::string preset = "fast";
  int res = 256;
  std::string out = "results";
  std::string variants = "dama,signed,free,no_label_smoothness,no_stage2,2dgs";
  double fit_noise = 1;  // × dama synth's default fitting noise (0: the exact body)
  bool rescore = false;  // evaluate finished runs again (data re-synthesised: same bytes + new gt)
};

struct Variant {
  std::string name, description;
  void (*apply)(dama::recon::ReconConfig&);
};

const std::vector<Variant>& all_variants() {
  static const std::vector<Variant> v = {
      {"dama", "DAMA (positive offsets)", [](dama::recon::ReconConfig&) {}},
      {"signed", "barycentric + signed offset",
       [](dama::recon::ReconConfig& c) { c.mean_param = "signed"; }},
      {"free", "free xyz", [](dama::recon::ReconConfig& c) { c.mean_param = "free"; }},
      {"no_label_smoothness", "without L_l",
       [](dama::recon::ReconConfig& c) { c.stage1.lambda_label = 0; }},
      {"no_stage2", "without stage 2",
       [](dama::recon::ReconConfig& c) { c.stage2.enabled = false; }},
      {"2dgs", "plain 2DGS", [](dama::recon::ReconConfig& c) { c.method = "2dgs"; }},
      {"no_body_refinement", "the body fit as given (no refinement)",
       [](dama::recon::ReconConfig& c) { c.stage1.refine_body = false; }},
      {"joint_body", "the body refined in stage 3's joint step too",
       [](dama::recon::ReconConfig& c) { c.stage3.joint_body = true; }},
      // Stage-3 recipe ablations (one switch each, then all of them: the previous recipe).
      {"no_hull", "offsets start on the body, not at the visual hull",
       [](dama::recon::ReconConfig& c) { c.stage3.init_offsets_from_hull = false; }},
      {"decay_position", "position rates decayed in stage 3",
       [](dama::recon::ReconConfig& c) { c.stage3.decay_position = true; }},
      {"grey_init", "colours start grey",
       [](dama::recon::ReconConfig& c) { c.stage3.init_color_from_images = false; }},
      {"no_skin_under", "no skin under the garments",
       [](dama::recon::ReconConfig& c) { c.stage3.skin_under_garments = false; }},
      {"distance_on_mean", "L_d on the lifted mean",
       [](dama::recon::ReconConfig& c) { c.stage3.distance_on_surface = false; }},
      {"hair_priors", "L_d and L_r on hair too",
       [](dama::recon::ReconConfig& c) { c.stage3.hair_priors = true; }},
      {"joint_no_rotations", "joint step without rotations",
       [](dama::recon::ReconConfig& c) { c.stage3.joint_rotations = false; }},
      {"joint_no_colors", "joint step without colours",
       [](dama::recon::ReconConfig& c) { c.stage3.joint_colors = false; }},
      {"joint_no_scales", "joint step without scales and opacities",
       [](dama::recon::ReconConfig& c) { c.stage3.joint_scales = false; }},
      {"thin_exact", "garment scales pulled to the thin scale from both sides",
       [](dama::recon::ReconConfig& c) { c.stage3.thin_scale_cap = false; }},
      {"previous_recipe", "all of the above (the previous stage 3)",
       [](dama::recon::ReconConfig& c) {
         auto& s = c.stage3;
         s.init_offsets_from_hull = s.init_color_from_images = s.skin_under_garments = false;
         s.distance_on_surface = s.joint_rotations = s.joint_colors = false;
         s.joint_scales = s.thin_scale_cap = false;
         s.decay_position = s.hair_priors = true;
       }},
  };
  return v;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, sep)) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

// "0-4" or "0,2,5" → subject ids.
std::vector<int> parse_subjects(const std::string& s) {
  std::vector<int> ids;
  try {
    for (const auto& part : split(s, ',')) {
      const auto dash = part.find('-');
      const int a = std::stoi(part.substr(0, dash));
      const int b = dash == std::string::npos ? a : std::stoi(part.substr(dash + 1));
      for (int k = a; k <= b; ++k) ids.push_back(k);
    }
  } catch (const std::exception&) {
    throw dama::Error("--subjects",
                      "expected a range like 0-4 or a list like 0,2,5, got '" + s + "'");
  }
  dama::require(!ids.empty(), "--subjects", "no subjects");
  return ids;
}

const Variant& find_variant(const std::string& name) {
  for (const auto& v : all_variants()) {
    if (v.name == name) return v;
  }
  throw dama::Error("--variants", "unknown variant '" + name + "'");
}

dama::Json evaluate_run(const fs::path& run, const fs::path& data) {
  dama::eval::EvalOptions eo;
  eo.offset_histogram_png = (run / "offset_error.png").string();
  return dama::eval::to_json(dama::eval::evaluate(dama::avatar::load_avatar(run), data, eo));
}

// Synthesises (if needed), reconstructs (if needed, resuming) and evaluates one run; returns
// {metrics, summary, wall seconds}. With --rescore a finished run is evaluated again and keeps
// its reconstruction time.
dama::Json run_one(const Args& a, int subject, const Variant& v, bool synthesise) {
  const std::string tag = "subject_" + std::to_string(subject);
  const fs::path data = fs::path(a.out) / "data" / tag;
  if (synthesise || !fs::exists(data / "synth.json")) {
    dama::synth::SynthOptions s;
    s.subject = subject;
    s.resolution = a.res;
    s.fit_noise.rotation_deg *= a.fit_noise;
    s.fit_noise.shape *= a.fit_noise;
    s.fit_noise.translation *= a.fit_noise;
    s.overwrite = true;  // a folder without synth.json is an unfinished one
    dama::synth::synthesize(s, data);
  }
  const fs::path run = fs::path(a.out) / "runs" / tag / v.name;
  const fs::path record = run / "bench.json";
  if (fs::exists(record)) {
    dama::Json j = dama::read_json(record);
    if (!a.rescore) return j;
    dama::log_info("bench: re-evaluating subject ", subject, ", ", v.description);
    j["metrics"] = evaluate_run(run, data);
    dama::write_json(record, j);
    return j;
  }
  dama::log_info("bench: subject ", subject, ", ", v.description);
  const auto start = dama::Clock::now();
  dama::recon::ReconstructOptions o;
  o.data = data;
  o.out = run;
  o.config = dama::recon::preset_config(a.preset);
  v.apply(o.config);
  o.resume = fs::exists(run / "config.json");
  dama::recon::reconstruct(o);
  const double wall = dama::seconds_since(start);
  const dama::Json j = {{"subject", subject},
                        {"variant", v.name},
                        {"reconstruct_seconds", wall},
                        {"metrics", evaluate_run(run, data)},
                        {"summary", dama::read_json(run / "summary.json")}};
  dama::write_json(record, j);
  return j;
}

// Mean over subjects of a number at `path` (JSON pointer) in each run; NaN when absent.
double mean_of(const std::vector<dama::Json>& runs, const std::string& pointer) {
  double sum = 0;
  int n = 0;
  for (const auto& r : runs) {
    const dama::Json::json_pointer p(pointer);
    if (!r.contains(p) || !r.at(p).is_number()) continue;
    sum += r.at(p).get<double>();
    ++n;
  }
  return n ? sum / n : std::nan("");
}

std::string cell(double x, int digits) {
  if (std::isnan(x)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, x);
  return buf;
}

using Runs = std::map<std::string, std::vector<dama::Json>>;  // variant → one record per subject

// One table row per listed variant that ran: its description, then the mean of each column's
// JSON pointer over the subjects (an empty pointer: "n/a").
struct Column {
  std::string pointer;
  int digits;
};
void variant_rows(std::ostringstream& md, const Runs& runs,
                  const std::vector<std::string>& variants, const std::vector<Column>& columns) {
  for (const auto& v : variants) {
    const auto it = runs.find(v);
    if (it == runs.end()) continue;
    md << "| " << find_variant(v).description;
    for (const auto& c : columns) {
      md << " | "
         << (c.pointer.empty() ? std::string("n/a")
                               : cell(mean_of(it->second, c.pointer), c.digits));
    }
    md << " |\n";
  }
}

std::string tables(const Args& a, const std::vector<int>& subjects, const Runs& runs) {
  std::ostringstream md;
  md << "# dama bench\n\nCommand: `dama bench --subjects " << a.subjects << " --preset " << a.preset
     << " --res " << a.res << " --fit-noise " << a.fit_noise << " --variants " << a.variants
     << " --out " << a.out << "`\n\nMeans over " << subjects.size() << " synthetic subjects ("
     << a.subjects << "), test views at " << a.res << "², fitted body with "
     << (a.fit_noise == 0 ? std::string("no fitting noise (the exact body)")
                          : cell(a.fit_noise, 1) + " × dama synth's default fitting noise")
     << ". LPIPS: "
     << "n/a (no LPIPS weights). Penetration of all Gaussian means into the posed fitted body.\n\n";
  auto runs_of = [&runs](const std::string& variant) -> const std::vector<dama::Json>* {
    const auto it = runs.find(variant);
    return it == runs.end() ? nullptr : &it->second;
  };
  if (const auto* r = runs_of("dama")) {
    md << "## Table 1: full avatar\n\n| method | PSNR ↑ | SSIM ↑ | LPIPS ↓ | CD (mm) ↓ | PR (%) ↓ "
          "| PD (mm) ↓ | PR exact (%) ↓ | reconstruct (s) |\n| --- | ---: | ---: | ---: | ---: | "
          "---: "
          "| ---: | ---: | ---: |\n";
    variant_rows(md, runs, {"dama", "2dgs"},
                 {{"/metrics/psnr", 2},
                  {"/metrics/ssim", 4},
                  {"", 0},
                  {"/metrics/chamfer/mean_mm", 2},
                  {"/metrics/penetration_paper/rate_percent", 2},
                  {"/metrics/penetration_paper/depth_mm", 2},
                  {"/metrics/penetration_exact/rate_percent", 2},
                  {"/reconstruct_seconds", 0}});
    md << "\n";
    md << "## Table 2: per layer (DAMA)\n\nCD against the whole true layer, and against its part "
          "a view sees (as a scan holds it: a garment's part under another one is not in it).\n\n"
          "| layer | CD (mm) ↓ | CD, seen part (mm) ↓ | offset error, median (mm) ↓ | 90th "
          "percentile (mm) ↓ | subjects with it |\n| --- | ---: | ---: | ---: | ---: | ---: |\n";
    for (int label : dama::default_layer_order()) {
      const std::string name = dama::label_name(label);
      int n = 0;
      for (const auto& x : *r)
        n += x.contains(dama::Json::json_pointer("/metrics/layers/" + name)) ? 1 : 0;
      if (n == 0) continue;
      md << "| " << name << " | "
         << cell(mean_of(*r, "/metrics/layers/" + name + "/chamfer/mean_mm"), 2) << " | "
         << cell(mean_of(*r, "/metrics/layers/" + name + "/chamfer_visible/mean_mm"), 2) << " | "
         << cell(mean_of(*r, "/metrics/layers/" + name + "/offset_error/median_abs_mm"), 2) << " | "
         << cell(mean_of(*r, "/metrics/layers/" + name + "/offset_error/p90_abs_mm"), 2) << " | "
         << n << " |\n";
    }
    md << "\n";
  }
  md << "## Table 3: representation ablation\n\n| mean parameterisation | PSNR ↑ | CD (mm) ↓ | PR "
        "(%) ↓ | PD (mm) ↓ | "
        "PR exact (%) ↓ | reconstruct (s) |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: |\n";
  variant_rows(md, runs, {"dama", "signed", "free"},
               {{"/metrics/psnr", 2},
                {"/metrics/chamfer/mean_mm", 2},
                {"/metrics/penetration_paper/rate_percent", 2},
                {"/metrics/penetration_paper/depth_mm", 2},
                {"/metrics/penetration_exact/rate_percent", 2},
                {"/reconstruct_seconds", 0}});
  md << "\n## Table 4: segmentation ablation\n\n| variant | mIoU ↑ | mAcc ↑ | mF1 ↑ | face mIoU "
        "after stage 1 | after "
        "stage 2 |\n| --- | ---: | ---: | ---: | ---: | ---: |\n";
  variant_rows(md, runs, {"dama", "no_label_smoothness", "no_stage2"},
               {{"/metrics/miou", 4},
                {"/metrics/macc", 4},
                {"/metrics/mf1", 4},
                {"/metrics/face_label_miou/stage1", 4},
                {"/metrics/face_label_miou/stage2", 4}});
  md << "\n## Table 5: stage-3 recipe ablation\n\n| variant | PSNR ↑ | SSIM ↑ | mIoU ↑ | garment "
        "offset error, median (mm) ↓ | 90th percentile (mm) ↓ | CD (mm) ↓ | PR (%) ↓ | reconstruct "
        "(s) |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
  variant_rows(md, runs,
               {"dama", "no_hull", "decay_position", "grey_init", "no_skin_under",
                "distance_on_mean", "hair_priors", "joint_no_rotations", "joint_no_colors",
                "joint_no_scales", "thin_exact", "previous_recipe"},
               {{"/metrics/psnr", 2},
                {"/metrics/ssim", 4},
                {"/metrics/miou", 4},
                {"/metrics/garment_offset_error/median_abs_mm", 2},
                {"/metrics/garment_offset_error/p90_abs_mm", 2},
                {"/metrics/chamfer/mean_mm", 2},
                {"/metrics/penetration_paper/rate_percent", 2},
                {"/reconstruct_seconds", 0}});
  md << "\n## Table 6: body-fit refinement\n\n| variant | joint error, given (mm) ↓ | refined (mm) "
        "↓ | vertex error, given (mm) ↓ | refined (mm) ↓ | PSNR ↑ | mIoU ↑ | CD (mm) ↓ | PR (%) ↓ "
        "| "
        "PR exact (%) ↓ | reconstruct (s) |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: | "
        "---: | "
        "---: | ---: | ---: |\n";
  variant_rows(md, runs, {"dama", "no_body_refinement", "joint_body"},
               {{"/metrics/body_error/given/joint_mm", 1},
                {"/metrics/body_error/refined/joint_mm", 1},
                {"/metrics/body_error/given/vertex_mm", 1},
                {"/metrics/body_error/refined/vertex_mm", 1},
                {"/metrics/psnr", 2},
                {"/metrics/miou", 4},
                {"/metrics/chamfer/mean_mm", 2},
                {"/metrics/penetration_paper/rate_percent", 2},
                {"/metrics/penetration_exact/rate_percent", 2},
                {"/reconstruct_seconds", 0}});
  return md.str();
}

void run(const Args& a) {
  const std::vector<int> subjects = parse_subjects(a.subjects);
  std::vector<const Variant*> variants;
  for (const auto& name : split(a.variants, ',')) variants.push_back(&find_variant(name));
  Runs runs;
  for (int s : subjects) {
    bool synthesise = a.rescore;  // once per subject
    for (const Variant* v : variants) {
      runs[v->name].push_back(run_one(a, s, *v, synthesise));
      synthesise = false;
    }
  }
  const std::string md = tables(a, subjects, runs);
  dama::write_file_atomic(fs::path(a.out) / "tables.md", md);
  std::fputs(md.c_str(), stdout);
}

void setup(CLI::App& cmd) {
  auto a = std::make_shared<Args>();
  cmd.add_option("--subjects", a->subjects,
                 "subject ids: a range 0-4 or a list 0,2,5 (default 0-2)");
  cmd.add_option("--preset", a->preset, "reconstruction preset (default fast)");
  cmd.add_option("--res", a->res, "image resolution of the synthesised data (default 256)");
  cmd.add_option("--out", a->out, "results directory (default results)");
  cmd.add_option("--fit-noise", a->fit_noise,
                 "body-fit noise of the synthesised data, × dama synth's default (default 1; 0: "
                 "exact fit)")
      ->check(CLI::NonNegativeNumber);
  cmd.add_flag("--rescore", a->rescore,
               "evaluate finished runs again with this version's metrics (the data is "
               "synthesised again first: the same files byte for byte, plus any ground truth "
               "this version adds); their reconstruction times are kept");
  cmd.add_option(
      "--variants", a->variants,
      "comma-separated: dama, signed, free, no_label_smoothness, no_stage2, 2dgs, "
      "no_body_refinement, and the stage-3 recipe ablations no_hull, decay_position, grey_init, "
      "no_skin_under, distance_on_mean, hair_priors, joint_no_rotations, joint_no_colors, "
      "joint_no_scales, thin_exact, previous_recipe "
      "(default: the first six)");
  cmd.callback([a] { run(*a); });
}

const dama::cli::Registration reg(
    "bench", "reconstruct synthetic subjects with DAMA and its ablations; tables", setup);

}  // namespace
