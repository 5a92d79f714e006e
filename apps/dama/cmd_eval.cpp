// dama eval: every metric of an avatar against a dataset's test views and ground truth.
#include <cstdio>
#include <memory>

#include "command.h"
#include "dama/avatar/layered_avatar.h"
#include "dama/core/json.h"
#include "dama/eval/evaluate.h"

namespace {

struct Args {
  std::string avatar, data, out, lpips_model, body_model, renders, device = "auto";
};

void setup(CLI::App& cmd) {
  auto args = std::make_shared<Args>();
  cmd.add_option("--avatar", args->avatar, "avatar directory (dama reconstruct --out)")->required();
  cmd.add_option("--data", args->data, "dataset directory with test views (and gt/)")->required();
  cmd.add_option("--out", args->out, "metrics JSON file (default: <avatar>/metrics.json)");
  cmd.add_option("--lpips-model", args->lpips_model,
                 "LPIPS as a TorchScript module: forward(a, b), (1,3,H,W) in [-1,1]");
  cmd.add_option("--body-model", args->body_model,
                 "SMPL-X model file or folder (body.model = smplx)");
  cmd.add_option("--renders", args->renders, "write each test view's RGB and label renders here");
  dama::cli::add_device_option(cmd, args->device, "where the test views are rendered");
  cmd.callback([args] {
    const dama::avatar::LayeredAvatar avatar = dama::avatar::load_avatar(args->avatar);
    dama::eval::EvalOptions o;
    o.lpips_model = args->lpips_model;
    o.body_model_path = args->body_model;
    o.renders_dir = args->renders;
    o.device = args->device;
    o.offset_histogram_png = args->avatar + "/offset_error.png";
    const dama::eval::EvalResult r = dama::eval::evaluate(avatar, args->data, o);
    const std::string out = args->out.empty() ? args->avatar + "/metrics.json" : args->out;
    dama::write_json(out, dama::eval::to_json(r));
    std::fputs(dama::eval::to_markdown(r).c_str(), stdout);
  });
}

const dama::cli::Registration reg("eval",
                                  "evaluate an avatar against a dataset (metrics JSON + table)",
                                  setup);

}  // namespace
