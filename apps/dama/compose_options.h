#pragma once
// Options shared by `dama transfer` and `dama layers`.
#include <CLI/CLI.hpp>

#include "command.h"
#include "dama/compose/transfer.h"

namespace dama::cli {

struct ComposeArgs {
  compose::RefineOptions refine;
  double gap_mm = 1000 * compose::kDefaultStackGap;
  std::string body_model;
  bool overwrite = false;
};

inline void add_compose_options(CLI::App& cmd, ComposeArgs& a) {
  cmd.add_option("--gap-mm", a.gap_mm,
                 "gap between stacked layers in millimetres (default 2; 0 = the paper's rule)")
      ->check(dama::cli::finite_in(0, 100));
  cmd.add_option("--iterations", a.refine.iterations, "refinement iterations (default 200)");
  cmd.add_option("--views", a.refine.views, "refinement views around the body (default 12)");
  cmd.add_option("--res", a.refine.resolution, "refinement render size in pixels (default 256)")
      ->check(CLI::Range(16, 8192));
  cmd.add_option("--seed", a.refine.seed, "refinement random seed (default 0)");
  add_device_option(cmd, a.refine.device, "where the refinement runs");
  cmd.add_option("--body-model", a.body_model, "SMPL-X model file or folder (smplx avatars)");
  cmd.add_flag("--overwrite", a.overwrite, "replace an existing --out avatar directory");
}

}  // namespace dama::cli
