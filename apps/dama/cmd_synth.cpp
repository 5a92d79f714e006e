// dama synth: synthetic clothed-avatar datasets with exact per-layer ground truth.
#include <cstdio>
#include <iostream>
#include <memory>

#include "command.h"
#include "dama/core/clock.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/synth/subject.h"
#include "dama/synth/synthesize.h"

namespace {

struct Options {
  bool list = false;
  int subject = -1;
  std::string out;
  dama::synth::SynthOptions synth;
};

void list_subjects(std::uint64_t seed) {
  std::printf("%d synthetic subjects (seed %llu):\n", dama::synth::kNumSubjects,
              static_cast<unsigned long long>(seed));
  for (int k = 0; k < dama::synth::kNumSubjects; ++k) {
    std::fputs(dama::synth::make_subject(k, seed).describe().c_str(), stdout);
  }
}

void run(const Options& o) {
  if (o.list) {
    list_subjects(o.synth.seed);
    return;
  }
  dama::require(o.subject >= 0, "--subject", "give --subject K (see --list) or --list");
  dama::require(!o.out.empty(), "--out", "give the output dataset directory");
  dama::synth::SynthOptions s = o.synth;
  s.subject = o.subject;
  const auto start = dama::Clock::now();
  const dama::synth::SynthReport r = dama::synth::synthesize(s, o.out);
  const double total = dama::seconds_since(start);
  dama::log_info("synth: wrote ", o.out, " (camera distance ", r.radius, " m) in ", total,
                 " s: body ", r.seconds_body, " s, garments ", r.seconds_dress, " s, render ",
                 r.seconds_render, " s, ground truth ", r.seconds_write, " s");
}

void setup(CLI::App& app) {
  auto o = std::make_shared<Options>();
  auto& s = o->synth;
  app.add_flag("--list", o->list, "describe the subjects and exit");
  app.add_option("--subject", o->subject, "subject id (0..9)");
  app.add_option("--out", o->out, "output dataset directory");
  app.add_option("--seed", s.seed, "seed for shapes, poses, colours and noise (default 0)");
  app.add_option("--res", s.resolution, "image width and height in pixels (default 512)");
  app.add_option("--supersample", s.supersample, "RGB anti-aliasing factor (default 3)");
  app.add_option("--train-views", s.rig.train_views, "training views on the circle (default 20)");
  app.add_option("--test-views", s.rig.test_views, "test views (default 12)");
  app.add_option("--fov", s.rig.fov_x_deg, "horizontal field of view, degrees (default 48.5)");
  app.add_option(
      "--radius", s.rig.radius,
      "camera distance in metres (default: the smallest >= 1.5 m that frames the subject)");
  app.add_option("--fit-noise-deg", s.fit_noise.rotation_deg,
                 "fitted body: joint rotation noise, degrees (default 3)");
  app.add_option("--fit-noise-shape", s.fit_noise.shape,
                 "fitted body: relative shape noise (default 0.015)");
  app.add_option("--fit-noise-transl", s.fit_noise.translation,
                 "fitted body: translation noise, metres (default 0.005)");
  app.add_option("--samples", s.samples, "points per ground-truth sample cloud (default 100000)");
  app.add_option("--body-faces", s.body_faces, "built-in body template faces (default 30000)");
  app.add_flag("--overwrite", s.overwrite, "replace an existing --out folder");
  app.add_flag("--export-glb", s.export_glb,
               "also write <out>/subject.glb: the body (\"Body\") and each garment (\"TShirt\", "
               "\"Trousers\", ...) as named, vertex-coloured meshes (metres, y up)");
  app.callback([o] { run(*o); });
}

const dama::cli::Registration reg("synth",
                                  "write a synthetic clothed-avatar dataset with ground truth",
                                  setup);

}  // namespace
