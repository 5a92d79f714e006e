// dama layers: list, reorder, remove and restack an avatar's layers.
#include <cstdio>
#include <memory>

#include "command.h"
#include "compose_options.h"
#include "dama/compose/transfer.h"
#include "dama/core/log.h"
#include "dama/render/rasterize.h"

namespace {

struct Args {
  std::string avatar, out, order, remove, refine;
  dama::cli::ComposeArgs compose;
};

void setup(CLI::App& cmd) {
  auto args = std::make_shared<Args>();
  cmd.add_option("--avatar", args->avatar, "avatar directory")->required();
  cmd.add_option("--out", args->out,
                 "new avatar directory (without it the layers and their checks are printed)");
  cmd.add_option("--order", args->order,
                 "new stacking order of (some of) the layers, body outwards: the named layers "
                 "take their current slots in this order, e.g. upper,lower tucks the shirt in");
  cmd.add_option("--remove", args->remove, "layers to remove");
  cmd.add_option("--refine", args->refine,
                 "layers to refine towards their look before restacking (default none)");
  dama::cli::add_compose_options(cmd, args->compose);
  cmd.callback([args] {
    dama::render::select_device(args->compose.refine.device);
    auto avatar = dama::avatar::load_avatar(args->avatar);
    dama::avatar::BodyReference body = avatar.body;
    if (!args->compose.body_model.empty()) body.model_path = args->compose.body_model;
    const auto rig = dama::avatar::make_rig(body, args->avatar + "/avatar.json");
    dama::avatar::check_anchors(avatar, rig, args->avatar);
    const bool edits = !args->order.empty() || !args->remove.empty() || !args->refine.empty();
    dama::require(args->out.empty() == !edits, "layers",
                  edits ? "--order, --remove and --refine need --out"
                        : "--out needs an edit (--order, --remove or --refine)");
    for (const auto& name : dama::compose::split_names(args->remove)) {
      dama::compose::remove_layer(avatar, name);
    }
    dama::compose::reorder_layers(avatar, dama::compose::split_names(args->order));
    if (!edits) {
      const auto check =
          dama::eval::check_pose(avatar, rig, dama::model::pose_rig(rig, avatar.body.params));
      dama::compose::ComposeReport r{{}, check};
      std::fputs(dama::compose::layer_table(r).c_str(), stdout);
      return;
    }
    const auto r =
        dama::compose::restack_and_refine(avatar, rig, dama::compose::split_names(args->refine),
                                          args->compose.refine, args->compose.gap_mm / 1000);
    const dama::Json report = {{"operation", "layers"},
                               {"avatar", args->avatar},
                               {"order", args->order},
                               {"remove", args->remove},
                               {"result", dama::compose::to_json(r)}};
    dama::compose::write_composed_avatar(args->out, avatar, rig, report, args->compose.overwrite);
    dama::log_info("avatar written to ", args->out, "\n", dama::compose::layer_table(r));
  });
}

const dama::cli::Registration reg("layers",
                                  "list, reorder or remove an avatar's layers (restacked, checked)",
                                  setup);

}  // namespace
