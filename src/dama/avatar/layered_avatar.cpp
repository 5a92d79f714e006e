#include "dama/avatar/layered_avatar.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include <set>

#include "dama/body/builtin.h"
#include "dama/body/smplx.h"
#include "dama/core/labels.h"
#include "dama/core/paths.h"
#include "dama/io/npz.h"
#include "dama/model/clearance.h"

namespace fs = std::filesystem;

namespace dama::avatar {
namespace {

io::Npz layer_to_npz(const Layer& layer) {
  const auto& g = layer.gaussians;
  io::Npz npz;
  auto put = [&](const std::string& key, const at::Tensor& t) {
    if (t.defined()) npz.arrays[key] = t.detach().to(at::kCPU).contiguous();
  };
  put("face_id", g.face_id);
  put("bary_logits", g.bary_logits);
  put("offset_raw", g.offset_raw);
  put("offset_base", g.offset_base);
  put("local_xyz", g.local_xyz);
  put("rot_rel", g.rot_rel);
  put("log_scale", g.log_scale);
  put("opacity", at::sigmoid(g.opacity_logit.detach()));
  put("color", g.features);
  return npz;
}

model::AnchoredGaussians layer_from_npz(const io::Npz& npz, model::MeanParam param) {
  model::AnchoredGaussians g;
  g.mean_param = param;
  auto get = [&](const std::string& key, std::int64_t cols) {
    const at::Tensor t = npz.get(key);
    require(t.dim() >= 1 && (cols == 0 ? t.dim() == 1 : (t.dim() == 2 && t.size(1) == cols)),
            npz.source, "array '" + key + "' has the wrong shape");
    require(key == "face_id" || at::isfinite(t).all().item<bool>(), npz.source,
            "array '" + key + "' has non-finite values");
    return key == "face_id" ? t.to(at::kLong) : t.to(at::kFloat);
  };
  g.face_id = get("face_id", 0);
  g.bary_logits = get("bary_logits", 3);
  g.offset_raw = get("offset_raw", 0);
  g.offset_base = npz.has("offset_base") ? get("offset_base", 0) : at::zeros_like(g.offset_raw);
  if (param == model::MeanParam::kFree) g.local_xyz = get("local_xyz", 3);
  g.rot_rel = get("rot_rel", 4);
  g.log_scale = get("log_scale", 2);
  const auto opacity = get("opacity", 0).clamp(1e-6, 1 - 1e-6);
  g.opacity_logit = at::log(opacity / (1 - opacity));
  g.features = get("color", 3);
  const std::int64_t n = g.face_id.size(0);
  for (const auto* t : {&g.bary_logits, &g.offset_raw, &g.offset_base, &g.rot_rel, &g.log_scale,
                        &g.opacity_logit, &g.features}) {
    require(t->size(0) == n, npz.source, "arrays disagree on the number of Gaussians");
  }
  return g;
}

}  // namespace

int LayeredAvatar::find(const std::string& name) const {
  for (int i = 0; i < static_cast<int>(layers.size()); ++i) {
    if (layers[i].name == name) return i;
  }
  return -1;
}

std::int64_t LayeredAvatar::num_gaussians() const {
  std::int64_t n = 0;
  for (const auto& l : layers) n += l.gaussians.size();
  return n;
}

void save_avatar(const fs::path& dir, const LayeredAvatar& avatar) {
  Json layers = Json::array();
  std::set<std::string> names;
  for (std::size_t i = 0; i < avatar.layers.size(); ++i) {
    const Layer& l = avatar.layers[i];
    require(names.insert(l.name).second, (dir / "avatar.json").string(),
            "duplicate layer name '" + l.name + "'");
    const std::string file = "layers/" + l.name + ".npz";
    io::write_npz(dir / file, layer_to_npz(l));
    layers.push_back({{"name", l.name},
                      {"label", label_name(l.label)},
                      {"order", i},
                      {"file", file},
                      {"mean_param", model::to_string(l.gaussians.mean_param)},
                      {"gaussians", l.gaussians.size()}});
  }
  body::write_body_params_npz(dir / "body.npz", avatar.body.params);
  if (avatar.body.given_params)
    body::write_body_params_npz(dir / "body_given.npz", *avatar.body.given_params);
  if (avatar.face_labels.stage1.defined() && avatar.face_labels.stage2.defined()) {
    io::Npz npz;
    npz.arrays["stage1"] = avatar.face_labels.stage1.to(at::kLong).contiguous();
    npz.arrays["stage2"] = avatar.face_labels.stage2.to(at::kLong).contiguous();
    io::write_npz(dir / "face_labels.npz", npz);
  }
  const Json j = {{"version", kAvatarVersion},
                  {"layers", layers},
                  {"body",
                   {{"model", avatar.body.model},
                    {"model_path", avatar.body.model_path},
                    {"gender", avatar.body.gender},
                    {"builtin_faces", avatar.body.builtin_faces},
                    {"subdivide", avatar.body.subdivide},
                    {"params", "body.npz"},
                    {"given_params", avatar.body.given_params ? Json("body_given.npz") : Json()}}},
                  {"config", avatar.config}};
  write_json(dir / "avatar.json", j);
}

LayeredAvatar load_avatar(const fs::path& dir) {
  const fs::path json_path = dir / "avatar.json";
  const std::string src = json_path.string();
  const Json j = read_json(json_path);
  require(json_get<int>(j, "version", src) == kAvatarVersion, src, "unsupported avatar version");
  LayeredAvatar avatar;
  const Json body = json_get<Json>(j, "body", src);
  avatar.body.model = json_get<std::string>(body, "model", src + ": body");
  avatar.body.model_path = json_get_or<std::string>(body, "model_path", "", src + ": body");
  avatar.body.gender = json_get_or<std::string>(body, "gender", "neutral", src + ": body");
  avatar.body.builtin_faces =
      json_get_or<std::int64_t>(body, "builtin_faces", 30000, src + ": body");
  avatar.body.subdivide = json_get_or<int>(body, "subdivide", 0, src + ": body");
  require(avatar.body.subdivide >= 0 && avatar.body.subdivide <= kMaxSubdivide,
          src + ": body.subdivide", "must be in 0.." + std::to_string(kMaxSubdivide));
  require(avatar.body.builtin_faces >= 1000 && avatar.body.builtin_faces <= 1000000,
          src + ": body.builtin_faces", "must be in 1000..1000000");
  avatar.body.params = body::read_body_params_npz(path_inside(
      dir, json_get<std::string>(body, "params", src + ": body"), src + ": body.params"));
  if (body.contains("given_params") && body.at("given_params").is_string())
    avatar.body.given_params = body::read_body_params_npz(
        path_inside(dir, body.at("given_params").get<std::string>(), src + ": body.given_params"));
  avatar.config = json_get_or<Json>(j, "config", Json::object(), src);
  if (fs::exists(dir / "face_labels.npz")) {
    const io::Npz npz = io::read_npz(dir / "face_labels.npz");
    for (const auto& [key, t] : {std::pair{"stage1", &avatar.face_labels.stage1},
                                 std::pair{"stage2", &avatar.face_labels.stage2}}) {
      *t = npz.get(key).to(at::kLong);
      require(t->dim() == 1, npz.source, std::string("array '") + key + "' must be 1-D");
    }
  }
  const Json layers = json_get<Json>(j, "layers", src);
  require(layers.is_array(), src, "'layers' must be an array");
  for (std::size_t i = 0; i < layers.size(); ++i) {
    const std::string field = src + ": layers[" + std::to_string(i) + "]";
    Layer l;
    l.name = json_get<std::string>(layers[i], "name", field);
    l.label = label_from_name(json_get<std::string>(layers[i], "label", field), field);
    const auto param = model::mean_param_from_string(
        json_get_or<std::string>(layers[i], "mean_param", "positive", field),
        field + ".mean_param");
    l.gaussians =
        layer_from_npz(io::read_npz(path_inside(
                           dir, json_get<std::string>(layers[i], "file", field), field + ".file")),
                       param);
    require(avatar.find(l.name) < 0, field, "duplicate layer name '" + l.name + "'");
    avatar.layers.push_back(std::move(l));
  }
  return avatar;
}

body::BodyModel load_body_model(const BodyReference& ref, const std::string& source) {
  if (ref.model == "builtin") {
    body::BuiltinOptions o;
    o.target_faces = ref.builtin_faces;
    return body::make_builtin_body(o);
  }
  if (ref.model == "smplx") {
    body::SmplxOptions o;
    o.gender = ref.gender;
    return body::load_smplx(ref.model_path, o);
  }
  throw Error(source, "unknown body model '" + ref.model + "' (builtin, smplx)");
}

model::BodyRig make_rig(const BodyReference& ref, const std::string& source) {
  return model::make_body_rig(load_body_model(ref, source), ref.subdivide);
}

void check_anchors(const LayeredAvatar& avatar, const model::BodyRig& rig,
                   const std::string& source) {
  const std::int64_t faces = rig.fine.num_faces();
  for (const Layer& layer : avatar.layers) {
    const at::Tensor& ids = layer.gaussians.face_id;
    if (layer.gaussians.size() == 0) continue;
    const std::int64_t lo = ids.min().item<std::int64_t>(), hi = ids.max().item<std::int64_t>();
    require(lo >= 0 && hi < faces, source,
            "layer '" + layer.name + "' anchors to faces " + std::to_string(lo) + ".." +
                std::to_string(hi) + ", but the body has faces 0.." + std::to_string(faces - 1));
  }
  for (const at::Tensor* labels : {&avatar.face_labels.stage1, &avatar.face_labels.stage2}) {
    require(!labels->defined() || labels->numel() == faces, source,
            "face_labels.npz holds " + std::to_string(labels->defined() ? labels->numel() : 0) +
                " labels for a body of " + std::to_string(faces) + " faces");
  }
}

void restack(LayeredAvatar& avatar, const model::AnchorSurface& surface, double gap,
             const at::Tensor& relief) {
  at::NoGradGuard no_grad;
  const std::int64_t nf = surface.faces.size(0);
  at::Tensor top = at::zeros({nf}, at::kFloat);      // largest total offset so far, per face
  at::Tensor covered = at::zeros({nf}, at::kFloat);  // 1 where a layer is already stacked
  for (auto& layer : avatar.layers) {
    auto& g = layer.gaussians;
    if (g.size() == 0) continue;
    at::Tensor base = top + gap * covered;
    if (relief.defined()) base = (base - relief * covered).clamp_min(0);
    g.offset_base = base.index_select(0, g.face_id).clone();
    const auto total = model::offsets(g, surface);
    model::raise_face_maximum(top, g.face_id, total);
    covered.index_fill_(0, g.face_id, 1.f);
  }
}

std::int64_t keep_clear_of_the_body(LayeredAvatar& avatar, const model::PosedRig& posed,
                                    int rounds) {
  std::int64_t total = 0;
  for (int round = 0; round < rounds; ++round) {
    std::int64_t lowered = 0;
    for (auto& l : avatar.layers) {
      lowered += model::lower_into_clearance(l.gaussians, posed.surface, posed.coarse_vertices,
                                             posed.coarse_faces);
    }
    if (lowered == 0) return total;
    total += lowered;
    restack(avatar, posed.surface);
  }
  // What is still inside sits on a stack that the layers below hold up (a garment over a skin
  // that is itself clear): compress the whole stack on those faces. Stacks still pressed in after
  // that rest on the layer below without a δ_min of their own (only there: a layer above then
  // stands just over the one below along its ray, and its height above the face can fall below it).
  const auto& s = posed.surface;
  const auto pressed_faces = [&] {
    auto pressed = at::zeros({s.faces.size(0)}, at::kBool);
    for (const auto& l : avatar.layers) {
      const auto& g = l.gaussians;
      if (g.size() == 0) continue;
      const auto inside = model::body_clearance(model::means(g, s), posed.coarse_vertices,
                                                posed.coarse_faces) < model::kClearanceMargin;
      pressed.index_fill_(0, g.face_id.masked_select(inside), true);
    }
    return pressed;
  };
  auto relieved = at::zeros({s.faces.size(0)}, at::kBool);
  for (int round = 0; round < 4 * rounds; ++round) {
    const auto pressed = pressed_faces();
    if (!pressed.any().item<bool>()) break;
    for (auto& l : avatar.layers) total += model::halve_offsets_on_faces(l.gaussians, pressed);
    if (round >= 2 * rounds) relieved |= pressed;
    restack(avatar, s, 0, s.delta_min * relieved);
  }
  return total;
}

std::int64_t drop_gaussians_inside_the_body(LayeredAvatar& avatar, const model::PosedRig& posed) {
  std::int64_t dropped = 0;
  for (auto& l : avatar.layers) {
    dropped += model::drop_inside_the_body(l.gaussians, posed.surface, posed.coarse_vertices,
                                           posed.coarse_faces);
  }
  return dropped;
}

AvatarSplats avatar_splats(const LayeredAvatar& avatar, const model::AnchorSurface& surface,
                           const std::vector<int>& which) {
  std::vector<int> layers = which;
  if (layers.empty()) {
    for (int i = 0; i < static_cast<int>(avatar.layers.size()); ++i) layers.push_back(i);
  }
  std::vector<at::Tensor> means, quats, scales, opac, colors, layer_of;
  for (int i : layers) {
    const auto& g = avatar.layers.at(i).gaussians;
    const auto w = model::to_world(g, surface);
    means.push_back(w.means);
    quats.push_back(w.quats);
    scales.push_back(w.scales);
    opac.push_back(w.opacities);
    colors.push_back(g.features);
    layer_of.push_back(at::full({g.size()}, i, at::kLong));
  }
  AvatarSplats out;
  if (layers.empty()) return out;
  out.geometry = {at::cat(means), at::cat(quats), at::cat(scales), at::cat(opac)};
  out.colors = at::cat(colors);
  out.layer_of = at::cat(layer_of);
  return out;
}

}  // namespace dama::avatar
