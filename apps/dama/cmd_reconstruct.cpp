// dama reconstruct: dataset directory → layered avatar directory.
#include "command.h"
#include "dama/core/json.h"
#include "dama/core/log.h"
#include "dama/recon/reconstruct.h"

namespace {

struct Args {
  std::string data, out, preset = "fast", config, body_model, mean_param, method, device = "auto";
  bool resume = false;
  int seed = -1;
};

void setup(CLI::App& cmd) {
  auto args = std::make_shared<Args>();
  cmd.add_option("--data", args->data, "dataset directory (scene.json, images/, masks/, body.npz)")
      ->required();
  cmd.add_option("--out", args->out, "avatar directory to write")->required();
  cmd.add_option("--preset", args->preset, "paper | fast | test (default fast)");
  cmd.add_option("--config", args->config,
                 "JSON file overriding preset values (see docs/reconstruction.md)");
  cmd.add_option("--body-model", args->body_model,
                 "SMPL-X model file or folder (for body.model = smplx)");
  cmd.add_option("--mean-param", args->mean_param,
                 "positive (default) | signed | free (Table 3 ablation)");
  cmd.add_option("--method", args->method, "dama (default) | 2dgs (the plain 2DGS baseline)");
  cmd.add_option("--seed", args->seed, "random seed (default: the config's, 0)");
  dama::cli::add_device_option(cmd, args->device, "where the optimisation loops run");
  cmd.add_flag("--resume", args->resume,
               "continue an interrupted run in --out from its checkpoints");
  cmd.callback([args] {
    dama::recon::ReconstructOptions o;
    o.data = args->data;
    o.out = args->out;
    o.config = dama::recon::preset_config(args->preset);
    if (!args->config.empty()) {
      o.config =
          dama::recon::config_from_json(dama::read_json(args->config), o.config, args->config);
    }
    if (!args->mean_param.empty()) o.config.mean_param = args->mean_param;
    if (!args->method.empty()) o.config.method = args->method;
    if (args->seed >= 0) o.config.seed = static_cast<std::uint64_t>(args->seed);
    o.body_model_path = args->body_model;
    o.resume = args->resume;
    o.device = args->device;
    const auto summary = dama::recon::reconstruct(o);
    std::string times;
    for (const auto& [stage, seconds] : summary.stage_seconds) {
      times += (times.empty() ? "" : ", ") + stage + " " +
               std::to_string(static_cast<int>(seconds + 0.5)) + " s";
    }
    dama::log_info("avatar written to ", o.out, " (", summary.gaussians, " Gaussians; ", times,
                   ")");
  });
}

const dama::cli::Registration reg("reconstruct",
                                  "reconstruct a layered avatar from a dataset directory", setup);

}  // namespace
