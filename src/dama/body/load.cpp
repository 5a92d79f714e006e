#include "dama/body/load.h"

#include "dama/core/error.h"

namespace dama::body {

BodyModel load_body_model(const BodySpec& spec) {
  require(spec.subdivide >= 0 && spec.subdivide <= 3, "subdivide",
          "subdivision levels must be 0..3");
  if (spec.model == "builtin") {
    const BodyModel model = make_builtin_body(spec.builtin);
    return spec.subdivide > 0 ? model.subdivided(spec.subdivide) : model;
  }
  if (spec.model == "smplx") {
    require(!spec.model_path.empty(), "model_path",
            "the SMPL-X body needs a model path (a folder with SMPLX_<GENDER>.npz); SMPL-X model "
            "files come from https://smpl-x.is.tue.mpg.de (free registration, licence required)");
    const BodyModel model = load_smplx(spec.model_path, spec.smplx);
    return spec.subdivide > 0 ? model.subdivided(spec.subdivide) : model;
  }
  throw Error("model", "unknown body model '" + spec.model + "' (use builtin or smplx)");
}

}  // namespace dama::body
