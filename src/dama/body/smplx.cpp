#include "dama/body/smplx.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cctype>
#include <vector>

#include "dama/body/skeleton.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/io/npz.h"

namespace dama::body {
namespace {

namespace fs = std::filesystem;

const char* const kWhereFrom =
    "SMPL-X model files are not distributed with dama: register (free, licence required) at "
    "https://smpl-x.is.tue.mpg.de, download the SMPL-X model (npz), and pass its folder or "
    "SMPLX_<GENDER>.npz with --model-path; or use the built-in body (--body builtin)";

std::string upper(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::toupper(c); });
  return s;
}

at::Tensor require_array(const io::Npz& npz, const std::string& key, int64_t dims) {
  require(npz.has(key), npz.source, "missing array '" + key + "' (is this a SMPL-X model file?)");
  const at::Tensor t = npz.get(key);
  require(t.dim() == dims, npz.source,
          "array '" + key + "' has " + std::to_string(t.dim()) + " dimensions, expected " +
              std::to_string(dims));
  return t;
}

at::Tensor as_double(const at::Tensor& t) {
  return t.to(at::kDouble).contiguous();
}

}  // namespace

fs::path find_smplx_file(const fs::path& path, const std::string& gender) {
  const std::string file = "SMPLX_" + upper(gender) + ".npz";
  std::vector<fs::path> tried;
  if (path.extension() == ".npz") {
    tried.push_back(path);
  } else {
    tried = {path / file, path / "smplx" / file};
  }
  for (const auto& p : tried) {
    if (fs::is_regular_file(p)) return p;
  }
  std::string list;
  for (const auto& p : tried) list += (list.empty() ? "" : ", ") + p.string();
  throw Error(tried.front().string(), "SMPL-X model not found (tried " + list + "). " + kWhereFrom);
}

BodyModel load_smplx(const fs::path& path, const SmplxOptions& opt) {
  const fs::path file = find_smplx_file(path, opt.gender);
  io::NpzReadOptions read_opts;
  read_opts.skip_object_arrays = true;
  const io::Npz npz = io::read_npz(file, read_opts);
  const std::string src = file.string();

  const at::Tensor v_template = as_double(require_array(npz, "v_template", 2));
  const int64_t V = v_template.size(0);
  require(v_template.size(1) == 3, src, "v_template must be (V,3)");
  const at::Tensor faces = require_array(npz, "f", 2).to(at::kLong).contiguous();
  const at::Tensor J_regressor = as_double(require_array(npz, "J_regressor", 2));
  const at::Tensor weights = as_double(require_array(npz, "weights", 2));
  const at::Tensor shapedirs = as_double(require_array(npz, "shapedirs", 3));
  const at::Tensor kintree = require_array(npz, "kintree_table", 2).to(at::kLong);
  const int64_t J = J_regressor.size(0);
  require(J == kNumJoints, src, "J_regressor has " + std::to_string(J) + " joints, SMPL-X has 55");
  require(J_regressor.size(1) == V, src, "J_regressor must be (55, V)");
  require(weights.size(0) == V && weights.size(1) == J, src, "weights must be (V, 55)");
  require(shapedirs.size(0) == V && shapedirs.size(1) == 3, src, "shapedirs must be (V, 3, S)");
  require(kintree.size(0) == 2 && kintree.size(1) == J, src, "kintree_table must be (2, 55)");

  // Shape and expression directions: v1.1 has 300 + 100, v1.0 has 10 + 10.
  const int64_t S_total = shapedirs.size(2);
  int64_t shape_avail = S_total, expr_offset = S_total, expr_avail = 0;
  if (S_total >= 400) {
    shape_avail = 300;
    expr_offset = 300;
    expr_avail = std::min<int64_t>(100, S_total - 300);
  } else if (S_total == 20) {
    shape_avail = 10;
    expr_offset = 10;
    expr_avail = 10;
  } else {
    log_warn(src, ": shapedirs has ", S_total, " directions (expected 400 or 20); using all ",
             "as shape directions and none for expressions");
  }
  const int64_t nb = std::min(opt.num_betas, shape_avail);
  const int64_t ne = std::min(opt.num_expression, expr_avail);
  const at::Tensor dirs =
      at::cat({shapedirs.narrow(2, 0, nb), shapedirs.narrow(2, expr_offset, ne)}, 2);

  LbsData d;
  d.name = "smplx";
  d.v_template = v_template.to(at::kFloat);
  d.faces = faces;
  d.shapedirs = dirs.to(at::kFloat);
  d.num_betas = nb;
  d.num_expression = ne;
  // J = J_regressor · (T + S·β) = J_regressor·T + (J_regressor·S)·β, exactly (linear).
  d.joint_template = at::matmul(J_regressor, v_template).to(at::kFloat);
  d.joint_shapedirs = at::matmul(J_regressor, dirs.reshape({V, 3 * (nb + ne)}))
                          .reshape({J, 3, nb + ne})
                          .to(at::kFloat);
  d.weights = weights.to(at::kFloat);
  if (opt.pose_correctives && npz.has("posedirs")) {
    const at::Tensor posedirs = as_double(npz.get("posedirs"));
    require(posedirs.dim() == 3 && posedirs.size(0) == V && posedirs.size(1) == 3 &&
                posedirs.size(2) == 9 * (J - 1),
            src, "posedirs must be (V, 3, 486)");
    d.posedirs = posedirs.reshape({3 * V, 9 * (J - 1)}).t().contiguous().to(at::kFloat);
  }
  d.parents.resize(J);
  for (int64_t i = 0; i < J; ++i) {
    const int64_t p = kintree[0][i].item<int64_t>();
    d.parents[i] = i == 0 ? -1 : p;  // the root's entry is −1 or 2³²−1 depending on the file
  }
  d.joint_names = joint_names();
  if (npz.has("hands_componentsl") && npz.has("hands_componentsr")) {
    d.hand_components_left = npz.get("hands_componentsl").to(at::kFloat).reshape({-1, 45});
    d.hand_components_right = npz.get("hands_componentsr").to(at::kFloat).reshape({-1, 45});
  }
  if (!opt.flat_hand_mean) {
    require(npz.has("hands_meanl") && npz.has("hands_meanr"), src,
            "missing hands_meanl/hands_meanr (or load with flat_hand_mean)");
    d.hand_mean_left = npz.get("hands_meanl").to(at::kFloat).reshape({45});
    d.hand_mean_right = npz.get("hands_meanr").to(at::kFloat).reshape({45});
  }
  log_verbose("loaded SMPL-X from ", src, ": ", V, " vertices, ", faces.size(0), " faces, ", nb,
              " betas, ", ne, " expression coefficients");
  return BodyModel(std::move(d), src);
}

}  // namespace dama::body
