#include "dama/body/body_params.h"

#include <ATen/ATen.h>

#include <algorithm>

#include <vector>

#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/io/npz.h"

namespace dama::body {
namespace {

enum class SizeRule { kAny, kExact, kHand };

struct Field {
  const char* name;
  at::Tensor BodyParams::*member;
  SizeRule rule;
  int64_t size;
};

const std::vector<Field>& fields() {
  static const std::vector<Field> f = {
      {"betas", &BodyParams::betas, SizeRule::kAny, 0},
      {"expression", &BodyParams::expression, SizeRule::kAny, 0},
      {"global_orient", &BodyParams::global_orient, SizeRule::kExact, 3},
      {"body_pose", &BodyParams::body_pose, SizeRule::kExact, 63},
      {"jaw_pose", &BodyParams::jaw_pose, SizeRule::kExact, 3},
      {"leye_pose", &BodyParams::leye_pose, SizeRule::kExact, 3},
      {"reye_pose", &BodyParams::reye_pose, SizeRule::kExact, 3},
      {"left_hand_pose", &BodyParams::left_hand_pose, SizeRule::kHand, 45},
      {"right_hand_pose", &BodyParams::right_hand_pose, SizeRule::kHand, 45},
      {"transl", &BodyParams::transl, SizeRule::kExact, 3},
  };
  return f;
}

void check_size(const Field& f, int64_t n, const std::string& source) {
  const std::string where = std::string("'") + f.name + "'";
  if (f.rule == SizeRule::kExact) {
    require(n == f.size, source,
            where + " must have " + std::to_string(f.size) + " values, not " + std::to_string(n));
  } else if (f.rule == SizeRule::kHand) {
    require(n >= 1 && n <= 45, source,
            where + " must have 45 axis-angle values or 1..44 PCA coefficients, not " +
                std::to_string(n));
  }
}

// Any shape → flat float32 with a size check.
at::Tensor flat_float(const at::Tensor& t, const Field& f, const std::string& source) {
  require(at::isFloatingType(t.scalar_type()) || at::isIntegralType(t.scalar_type(), false), source,
          std::string("'") + f.name + "' must be numeric");
  const at::Tensor out = t.to(at::kCPU, at::kFloat).reshape({-1}).contiguous().clone();
  check_size(f, out.numel(), source);
  require(at::isfinite(out).all().item<bool>(), source,
          std::string("'") + f.name + "' has a non-finite value");
  return out;
}

}  // namespace

BodyParams::BodyParams()
    : betas(at::zeros({10})),
      expression(at::zeros({10})),
      global_orient(at::zeros({3})),
      body_pose(at::zeros({63})),
      jaw_pose(at::zeros({3})),
      leye_pose(at::zeros({3})),
      reye_pose(at::zeros({3})),
      left_hand_pose(at::zeros({45})),
      right_hand_pose(at::zeros({45})),
      transl(at::zeros({3})) {}

void BodyParams::validate(const std::string& source) const {
  for (const Field& f : fields()) {
    const at::Tensor& t = this->*f.member;
    require(t.defined(), source, std::string("'") + f.name + "' is missing");
    check_size(f, t.numel(), source);
    require(at::isfinite(t.to(at::kFloat)).all().item<bool>(), source,
            std::string("'") + f.name + "' has a non-finite value");
  }
}

at::Tensor to_pose165(const BodyParams& p) {
  require(!p.left_hand_is_pca() && !p.right_hand_is_pca(), "hand pose",
          "hand poses are PCA coefficients; decode them with BodyModel::full_pose first");
  return at::cat({p.global_orient, p.body_pose, p.jaw_pose, p.leye_pose, p.reye_pose,
                  p.left_hand_pose, p.right_hand_pose})
      .to(at::kFloat)
      .reshape({-1});
}

BodyParams from_pose165(const at::Tensor& pose, const at::Tensor& transl, const at::Tensor& betas) {
  const at::Tensor p = pose.to(at::kCPU, at::kFloat).reshape({-1});
  require(p.numel() == 165, "pose",
          "a SMPL-X pose has 165 values, not " + std::to_string(p.numel()));
  BodyParams out;
  out.global_orient = p.narrow(0, 0, 3).clone();
  out.body_pose = p.narrow(0, 3, 63).clone();
  out.jaw_pose = p.narrow(0, 66, 3).clone();
  out.leye_pose = p.narrow(0, 69, 3).clone();
  out.reye_pose = p.narrow(0, 72, 3).clone();
  out.left_hand_pose = p.narrow(0, 75, 45).clone();
  out.right_hand_pose = p.narrow(0, 120, 45).clone();
  if (transl.defined()) out.transl = transl.to(at::kCPU, at::kFloat).reshape({-1}).clone();
  if (betas.defined()) out.betas = betas.to(at::kCPU, at::kFloat).reshape({-1}).clone();
  return out;
}

const std::vector<std::string>& param_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const Field& f : fields()) n.push_back(f.name);
    return n;
  }();
  return names;
}

at::Tensor* param_tensor(BodyParams& params, const std::string& name) {
  for (const Field& f : fields()) {
    if (name == f.name) return &(params.*f.member);
  }
  return nullptr;
}

std::string param_list() {
  std::string list;
  for (const std::string& n : param_names()) list += (list.empty() ? "" : ", ") + n;
  return list;
}

namespace {

bool is_param_name(const std::string& name) {
  const auto& names = param_names();
  return std::find(names.begin(), names.end(), name) != names.end();
}

}  // namespace

BodyParams read_body_params_npz(const std::filesystem::path& path) {
  io::NpzReadOptions opts;
  opts.skip_object_arrays = true;
  const io::Npz npz = io::read_npz(path, opts);
  const std::string source = path.string();
  for (const std::string& key : npz.skipped) {
    require(!is_param_name(key), source,
            "array '" + key + "' is an object array (pickled Python objects); save it as numbers");
  }
  BodyParams out;
  bool any = false;
  for (const Field& f : fields()) {
    if (!npz.has(f.name)) continue;
    out.*f.member = flat_float(npz.get(f.name), f, source + ": " + f.name);
    any = true;
  }
  const bool motion_keys =
      npz.has("trans") || npz.has("mocap_frame_rate") || npz.has("mocap_framerate");
  require(any, source,
          motion_keys ? "looks like an AMASS motion but has no 'poses' array"
                      : "holds none of the body parameters (" + param_list() + ")");
  const auto g = npz.strings.find("gender");
  if (g != npz.strings.end()) out.gender = g->second;
  for (const auto& [key, value] : npz.arrays) {
    bool known = false;
    for (const Field& f : fields()) known = known || key == f.name;
    if (!known) log_verbose(source, ": ignoring array '", key, "'");
  }
  return out;
}

void write_body_params_npz(const std::filesystem::path& path, const BodyParams& params) {
  params.validate(path.string());
  io::Npz npz;
  for (const Field& f : fields()) {
    npz.arrays[f.name] = (params.*f.member).to(at::kFloat).reshape({-1}).contiguous();
  }
  npz.strings["gender"] = params.gender;
  io::write_npz(path, npz);
}

BodyParams body_params_from_json(const Json& json, const std::string& source) {
  require(json.is_object(), source, "body parameters must be a JSON object");
  for (const auto& [key, value] : json.items()) {
    require(key == "gender" || is_param_name(key), source,
            "unknown body parameter '" + key + "' (" + param_list() + ", gender)");
  }
  BodyParams out;
  for (const Field& f : fields()) {
    if (!json.contains(f.name)) continue;
    std::vector<double> values;
    std::vector<const Json*> stack = {&json.at(f.name)};
    while (!stack.empty()) {  // flatten nested arrays in order
      const Json* j = stack.back();
      stack.pop_back();
      if (j->is_array()) {
        for (auto it = j->rbegin(); it != j->rend(); ++it) stack.push_back(&*it);
      } else {
        require(j->is_number(), source, std::string("'") + f.name + "' must hold numbers");
        values.push_back(j->get<double>());
      }
    }
    out.*f.member = flat_float(at::tensor(values, at::kDouble), f, source + ": " + f.name);
  }
  out.gender = json_get_or<std::string>(json, "gender", out.gender, source);
  return out;
}

Json body_params_to_json(const BodyParams& params) {
  Json j = Json::object();
  for (const Field& f : fields()) {
    const at::Tensor t = (params.*f.member).to(at::kDouble).contiguous().reshape({-1});
    j[f.name] = std::vector<double>(t.data_ptr<double>(), t.data_ptr<double>() + t.numel());
  }
  j["gender"] = params.gender;
  return j;
}

BodyParams read_body_params(const std::filesystem::path& path) {
  const std::string ext = path.extension().string();
  if (ext == ".json") return body_params_from_json(read_json(path), path.string());
  require(ext == ".npz", path.string(), "body parameters must be a .npz or .json file");
  return read_body_params_npz(path);
}

void write_body_params(const std::filesystem::path& path, const BodyParams& params) {
  const std::string ext = path.extension().string();
  if (ext == ".json") {
    params.validate(path.string());
    write_json(path, body_params_to_json(params));
    return;
  }
  require(ext == ".npz", path.string(), "body parameters must be written as .npz or .json");
  write_body_params_npz(path, params);
}

BodyParams canonical_params(const BodyParams& p) {
  BodyParams c;
  c.betas = p.betas.clone();
  c.expression = p.expression.clone();
  c.gender = p.gender;
  return c;
}

}  // namespace dama::body
