// dama transfer: move a garment (or hair) layer from one avatar onto another, stacked in the
// user's order and refined.
#include <cstdio>
#include <memory>

#include "command.h"
#include "compose_options.h"
#include "dama/compose/transfer.h"
#include "dama/core/log.h"
#include "dama/render/rasterize.h"

namespace {

struct Args {
  std::string from, layer, to, out, name, replace, order, previews;
  bool no_refine = false;
  dama::cli::ComposeArgs compose;
};

void setup(CLI::App& cmd) {
  auto args = std::make_shared<Args>();
  cmd.add_option("--from", args->from, "source avatar directory")->required();
  cmd.add_option("--layer", args->layer, "the source layer to transfer (e.g. outer, hair)")
      ->required();
  cmd.add_option("--to", args->to, "target avatar directory")->required();
  cmd.add_option("--out", args->out, "new avatar directory to write")->required();
  cmd.add_option("--name", args->name, "the layer's name in the result (default: its own)");
  cmd.add_option("--replace", args->replace, "target layers to remove first, e.g. upper");
  cmd.add_option("--order", args->order,
                 "stacking order of (some of) the result's layers, body outwards, e.g. "
                 "skin,shoes,upper,lower,outer");
  cmd.add_option("--previews", args->previews,
                 "write naive_*, stacked_* and refined_* previews (front, back) here");
  cmd.add_flag("--no-refine", args->no_refine, "stack only, do not refine the moved layer");
  dama::cli::add_compose_options(cmd, args->compose);
  cmd.callback([args] {
    dama::render::select_device(args->compose.refine.device);
    const auto source = dama::avatar::load_avatar(args->from);
    auto target = dama::avatar::load_avatar(args->to);
    dama::avatar::BodyReference body = target.body;
    if (!args->compose.body_model.empty()) body.model_path = args->compose.body_model;
    const auto rig = dama::avatar::make_rig(body, args->to + "/avatar.json");
    dama::avatar::check_anchors(target, rig, args->to);
    dama::avatar::check_anchors(source, rig, args->from);
    dama::compose::TransferOptions o;
    o.layer = args->layer;
    o.name = args->name;
    o.replace = dama::compose::split_names(args->replace);
    o.order = dama::compose::split_names(args->order);
    o.gap = args->compose.gap_mm / 1000;
    o.refine = !args->no_refine;
    o.refine_options = args->compose.refine;
    o.previews = args->previews;
    const auto r = dama::compose::transfer_layer(source, target, rig, o);
    const dama::Json report = {
        {"operation", "transfer"}, {"from", args->from},
        {"layer", args->layer},    {"to", args->to},
        {"name", r.name},          {"result", dama::compose::to_json(r.report)}};
    dama::compose::write_composed_avatar(args->out, target, rig, report, args->compose.overwrite);
    dama::log_info("layer '", r.name, "' added; avatar written to ", args->out, "\n",
                   dama::compose::layer_table(r.report));
  });
}

const dama::cli::Registration reg("transfer",
                                  "move a garment or hair layer onto another avatar (stacked, "
                                  "refined, checked)",
                                  setup);

}  // namespace
