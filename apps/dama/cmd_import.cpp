// dama import: a part-labelled clothed mesh (glTF/GLB, OBJ, PLY, ...) → a dataset with a fitted
// body, ready for `dama reconstruct` and `dama eval`.
#include <memory>

#include "command.h"
#include "dama/core/clock.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/importer/import_subject.h"

namespace {

struct Options {
  std::string mesh, parts, out, model_path, body_params;
  std::vector<std::string> ignore;
  dama::importer::ImportOptions import;
};

void run(const Options& o) {
  dama::require(!o.mesh.empty(), "--mesh", "give the subject's mesh file");
  dama::require(!o.out.empty(), "--out", "give the output dataset directory");
  dama::importer::ImportOptions i = o.import;
  i.mesh = o.mesh;
  i.labels.map = o.parts;
  i.labels.ignore = o.ignore;
  i.model_path = o.model_path;
  i.body_params = o.body_params;
  const auto start = dama::Clock::now();
  const dama::importer::ImportReport r = dama::importer::import_subject(i, o.out);
  const double total = dama::seconds_since(start);
  dama::log_info("import: wrote ", o.out, " (", r.parts, " parts, ", r.faces, " faces) in ", total,
                 " s: read ", r.seconds_read, " s, body fit ", r.seconds_fit, " s, render ",
                 r.seconds_render, " s, ground truth ", r.seconds_write, " s");
  if (r.fit.poor) {
    dama::log_warn("import: the body fit is ", r.fit.verdict,
                   "; look at fit.png before reconstructing (--body-params to give a fit)");
  }
}

void setup(CLI::App& app) {
  auto o = std::make_shared<Options>();
  auto& i = o->import;
  app.add_option("--mesh", o->mesh, "the subject: .glb/.gltf, .obj (+ .mtl), .ply, ...");
  app.add_option("--parts", o->parts,
                 "parts.json (ordered rules: node/mesh/material globs → label) or a per-face "
                 "label .npy (default: from the part names)");
  app.add_option("--ignore", o->ignore, "leave out parts whose names match this glob (repeatable)");
  app.add_option("--out", o->out, "output dataset directory");
  app.add_option("--body", i.body_model, "body model to fit: builtin (default) or smplx");
  app.add_option("--model-path", o->model_path, "SMPL-X model file or folder (--body smplx)");
  app.add_option("--gender", i.gender, "SMPL-X gender: neutral (default), male, female");
  app.add_option("--body-params", o->body_params,
                 "a given body fit (.npz/.json, in the mesh's frame) to start from");
  app.add_option("--fit-iterations", i.fit.iterations, "body fit iterations (default 300)")
      ->check(CLI::Range(0, 100000));
  app.add_option("--up", i.placement.up, "the file's up axis: y (default), z, x, -y, -z or -x");
  app.add_option("--scale", i.placement.scale,
                 "metres per file unit (default: from the subject's height)")
      ->check(dama::cli::finite_in(1e-6, 1e6));
  app.add_option("--res", i.resolution, "image width and height in pixels (default 512)");
  app.add_option("--supersample", i.supersample, "RGB anti-aliasing factor (default 3)");
  app.add_option("--train-views", i.rig.train_views, "training views (default 20)");
  app.add_option("--test-views", i.rig.test_views, "test views (default 12)");
  app.add_option("--samples", i.samples, "points per ground-truth sample cloud (default 100000)");
  app.add_option("--body-faces", i.body_faces,
                 "built-in body template faces of gt/face_labels.npy (default 30000)")
      ->check(CLI::Range(int64_t{1000}, int64_t{1000000}));
  app.add_option("--seed", i.fit.seed, "seed of the fit's samples and the ground-truth samples");
  app.add_flag("--overwrite", i.overwrite, "replace an existing --out folder");
  app.callback([o] { run(*o); });
}

const dama::cli::Registration reg("import",
                                  "turn a part-labelled clothed mesh into a dataset with a fitted "
                                  "body",
                                  setup);

}  // namespace
