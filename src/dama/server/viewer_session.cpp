#include "dama/server/viewer_session.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <set>
#include <utility>

#include "dama/animate/animate.h"
#include "dama/compose/transfer.h"
#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/core/progress.h"
#include "dama/eval/layer_checks.h"
#include "dama/io/dataset.h"
#include "dama/io/splat_ply.h"

namespace fs = std::filesystem;

namespace dama::server {

// What the page draws: the composition placed in the shown pose (kept clear of the body as
// `dama animate` does), each layer's splats as PLY bytes, the checks of that pose.
struct Shown {
  avatar::LayeredAvatar avatar;  // posed composition
  model::AnchorSurface surface;
  std::map<std::string, std::string> ply;  // layer name → PLY bytes
  Json checks;
  Json bounds;
};

struct ViewerSession::Slot {
  fs::path path;
  std::string title;
  std::unique_ptr<model::BodyRig> rig;
  std::optional<animate::PoseSequence> sequence;
  avatar::LayeredAvatar composition;  // in the avatar's own pose
  Shown shown;
  std::set<std::string> hidden;
  int frame = -1;
  std::int64_t version = 0;                      // bumped by every change of what is shown
  std::map<std::string, std::int64_t> revision;  // per layer: bumped when its splats change
  std::int64_t revisions = 0;
  bool busy = false;
  Json history = Json::array();
};

namespace {

avatar::LayeredAvatar deep_copy(const avatar::LayeredAvatar& a) {
  avatar::LayeredAvatar copy = a;
  for (auto& layer : copy.layers) layer.gaussians = compose::copy_gaussians(layer.gaussians);
  return copy;
}

io::SplatCloud splat_cloud(const avatar::LayeredAvatar& a, const model::AnchorSurface& surface,
                           const std::vector<int>& layers) {
  const avatar::AvatarSplats s = avatar::avatar_splats(a, surface, layers);
  return {s.geometry.means, s.geometry.quats, s.geometry.scales, s.geometry.opacities,
          s.colors.clamp(0, 1)};
}

Json check_json(const eval::PoseCheck& check) {
  return {{"body_penetration_paper_percent", check.body_paper.rate_percent},
          {"body_penetration_exact_percent", check.body_exact.rate_percent},
          {"worst_layer_offset_violation_percent", check.worst_layer_offset_violation()},
          {"worst_layer_height_violation_percent", check.worst_layer_height_violation()},
          {"summary", eval::summary(check)},
          {"detail", eval::to_json(check)}};
}

Json bounds_json(const at::Tensor& means) {  // means: (N,3), N > 0
  const at::Tensor lo = std::get<0>(means.min(0)).to(at::kDouble).contiguous();
  const at::Tensor hi = std::get<0>(means.max(0)).to(at::kDouble).contiguous();
  const double* l = lo.data_ptr<double>();
  const double* h = hi.data_ptr<double>();
  return {{"min", {l[0], l[1], l[2]}}, {"max", {h[0], h[1], h[2]}}};
}

// A dataset camera as a viewpoint for the page: centre, viewing direction, up (y down in
// OpenCV), vertical field of view.
Json viewpoint_json(const geometry::Camera& c) {
  const geometry::Vec3 eye = c.centre();
  const geometry::Vec3 ahead = c.to_world({0, 0, 1});
  const geometry::Vec3 below = c.to_world({0, 1, 0});
  const double fov_y = 2 * std::atan(0.5 * c.height / c.fy()) * 180 / M_PI;
  return {{"name", c.name},
          {"position", {eye.x, eye.y, eye.z}},
          {"forward", {ahead.x - eye.x, ahead.y - eye.y, ahead.z - eye.z}},
          {"up", {eye.x - below.x, eye.y - below.y, eye.z - below.z}},
          {"fov_y_deg", fov_y},
          {"width", c.width},
          {"height", c.height}};
}

Json mean_color(const avatar::Layer& layer) {  // RGB in [0,1]; null for an empty layer
  if (layer.gaussians.size() == 0) return nullptr;
  const at::Tensor m =
      layer.gaussians.features.detach().clamp(0, 1).mean(0).to(at::kDouble).contiguous();
  const double* c = m.data_ptr<double>();
  return {c[0], c[1], c[2]};
}

void require_layer(const avatar::LayeredAvatar& a, const std::string& name) {
  if (a.find(name) < 0) throw RequestError(404, "no layer named '" + name + "'");
}

bool inside(const fs::path& path, const fs::path& dir) {
  const fs::path p = fs::weakly_canonical(path), d = fs::weakly_canonical(dir);
  auto mismatch = std::mismatch(d.begin(), d.end(), p.begin(), p.end());
  return mismatch.first == d.end();
}

// own_pose_checks: the checks of `composition` in `params` when the caller has them (an edit
// that ended with compose::restack_and_refine, which keeps the layers clear of the body in the
// avatar's own pose): then nothing is lowered or checked again.
Shown compute_shown(const model::BodyRig& rig, const avatar::LayeredAvatar& composition,
                    const body::BodyParams& params, const Json& own_pose_checks = nullptr) {
  at::NoGradGuard no_grad;
  const model::PosedRig posed = model::pose_rig(rig, params);
  Shown s;
  if (own_pose_checks.is_null()) {
    s.avatar = animate::pose_avatar(composition, posed).avatar;
    s.checks = check_json(eval::check_pose(s.avatar, rig, posed));
  } else {
    s.avatar = composition;
    s.checks = own_pose_checks;
  }
  s.surface = posed.surface;
  std::vector<at::Tensor> means;  // each layer's, for the bounds
  for (int i = 0; i < static_cast<int>(s.avatar.layers.size()); ++i) {
    const auto& layer = s.avatar.layers[i];
    if (layer.gaussians.size() == 0) continue;
    const io::SplatCloud cloud = splat_cloud(s.avatar, s.surface, {i});
    s.ply[layer.name] = io::splat_ply_bytes(cloud, 1e-4f, "layer '" + layer.name + "'");
    means.push_back(cloud.means);
  }
  s.bounds = means.empty() ? Json() : bounds_json(at::cat(means));
  return s;
}

}  // namespace

// A layer keeps its revision while its splats stay byte-identical, so the page reloads only the
// layers that an operation changed.
void ViewerSession::update_revisions(Slot& s, const Shown& next) {
  std::map<std::string, std::int64_t> revision;
  for (const auto& [name, bytes] : next.ply) {
    const auto old = s.shown.ply.find(name);
    const bool same = old != s.shown.ply.end() && old->second == bytes && s.revision.count(name);
    revision[name] = same ? s.revision.at(name) : ++s.revisions;
  }
  s.revision = std::move(revision);
}

int parse_avatar_index(const std::string& text, int count) {
  if (text.empty()) return 0;
  if (text.size() > 6 || !std::all_of(text.begin(), text.end(), ::isdigit)) {
    throw RequestError(400, "avatar must be an index, got '" + text + "'");
  }
  const int i = std::stoi(text);
  if (i >= count) throw RequestError(404, "no avatar " + text);
  return i;
}

ViewerSession::ViewerSession(const SessionOptions& options)
    : options_(options), progress_(std::make_shared<Progress>()) {
  require(!options.avatars.empty(), "--avatar", "at least one avatar is needed");
  for (const auto& path : options.avatars) {
    auto s = std::make_unique<Slot>();
    s->path = path;
    s->title = fs::absolute(path).lexically_normal().filename().string();
    if (s->title.empty()) {
      s->title = fs::absolute(path).lexically_normal().parent_path().filename().string();
    }
    s->composition = avatar::load_avatar(path);
    avatar::BodyReference body = s->composition.body;
    if (!options.body_model.empty()) body.model_path = options.body_model;
    s->rig =
        std::make_unique<model::BodyRig>(avatar::make_rig(body, (path / "avatar.json").string()));
    avatar::check_anchors(s->composition, *s->rig, path.string());
    if (!options.motion.empty()) {
      s->sequence =
          animate::load_pose_sequence(options.motion, options.sequence, s->composition.body.params);
    }
    Shown shown = compute_shown(*s->rig, s->composition, s->composition.body.params);
    update_revisions(*s, shown);
    s->shown = std::move(shown);
    slots_.push_back(std::move(s));
  }
  if (!options.data.empty()) {
    for (const auto& v : io::read_dataset(options.data).views) cameras_.push_back(v.camera);
  }
  // Long operations report their progress to the page through /api/progress.
  std::weak_ptr<Progress> weak = progress_;
  std::mutex* mutex = &mutex_;
  set_progress_observer(
      [weak, mutex](const std::string& stage, long done, long total, const ProgressBar::Values&) {
        if (auto p = weak.lock()) {
          std::lock_guard<std::mutex> lock(*mutex);
          p->stage = stage;
          p->done = done;
          p->total = total;
        }
      });
}

ViewerSession::~ViewerSession() {
  set_progress_observer(nullptr);
}

int ViewerSession::num_avatars() const {
  return static_cast<int>(slots_.size());
}

ViewerSession::Slot& ViewerSession::slot(int avatar) {
  if (avatar < 0 || avatar >= num_avatars()) {
    throw RequestError(404, "no avatar " + std::to_string(avatar));
  }
  return *slots_[avatar];
}

const ViewerSession::Slot& ViewerSession::slot(int avatar) const {
  return const_cast<ViewerSession*>(this)->slot(avatar);
}

Json ViewerSession::overview() const {
  std::lock_guard<std::mutex> lock(mutex_);
  Json avatars = Json::array();
  for (int i = 0; i < num_avatars(); ++i) {
    const Slot& s = *slots_[i];
    avatars.push_back({{"index", i},
                       {"title", s.title},
                       {"path", s.path.string()},
                       {"gaussians", s.composition.num_gaussians()},
                       {"layers", layers_locked(s)}});
  }
  Json cameras = Json::array();
  for (const auto& c : cameras_) cameras.push_back(viewpoint_json(c));
  const auto& first = *slots_.front();
  return {{"avatars", avatars},
          {"frames", first.sequence ? static_cast<int>(first.sequence->frames.size()) : 0},
          {"fps", first.sequence ? first.sequence->fps : 0.0},
          {"motion", options_.motion.string()},
          {"cameras", cameras}};
}

Json ViewerSession::layers_locked(const Slot& s) const {
  Json out = Json::array();
  for (const auto& layer : s.composition.layers) {
    const auto rgb = label_color(layer.label);
    char color[8];
    std::snprintf(color, sizeof color, "#%02x%02x%02x", rgb[0], rgb[1], rgb[2]);
    out.push_back({{"name", layer.name},
                   {"color", color},
                   {"label", layer.label},
                   {"label_name", label_name(layer.label)},
                   {"gaussians", layer.gaussians.size()},
                   {"mean_color", mean_color(layer)},
                   {"revision", s.revision.count(layer.name) ? s.revision.at(layer.name) : -1},
                   {"visible", s.hidden.count(layer.name) == 0}});
  }
  return out;
}

Json ViewerSession::layers(int avatar) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return layers_locked(slot(avatar));
}

Json ViewerSession::state_locked(const Slot& s) const {
  return {{"title", s.title},
          {"path", s.path.string()},
          {"version", s.version},
          {"busy", s.busy},
          {"frame", s.frame},
          {"frames", s.sequence ? static_cast<int>(s.sequence->frames.size()) : 0},
          {"layers", layers_locked(s)},
          {"checks", s.shown.checks},
          {"bounds", s.shown.bounds},
          {"history", s.history}};
}

Json ViewerSession::state(int avatar) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return state_locked(slot(avatar));
}

Json ViewerSession::progress() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return {{"running", progress_->running},
          {"operation", progress_->operation},
          {"stage", progress_->stage},
          {"done", progress_->done},
          {"total", progress_->total}};
}

Json ViewerSession::set_visible(int avatar, const std::string& layer, bool visible) {
  std::lock_guard<std::mutex> lock(mutex_);
  Slot& s = slot(avatar);
  require_layer(s.composition, layer);
  if (visible) {
    s.hidden.erase(layer);
  } else {
    s.hidden.insert(layer);
  }
  return state_locked(s);
}

ViewerSession::Slot& ViewerSession::claim(int avatar, const std::string& operation) {
  Slot& s = slot(avatar);
  if (s.busy || progress_->running) {
    throw RequestError(409, "another operation is running; try again when it has finished");
  }
  s.busy = true;
  *progress_ = {true, operation, "", 0, 0};
  return s;
}

void ViewerSession::release(Slot& s) {
  std::lock_guard<std::mutex> lock(mutex_);
  s.busy = false;
  progress_->running = false;
}

template <typename Op>
Json ViewerSession::edit(int avatar, const std::string& operation, Op&& op) {
  avatar::LayeredAvatar work;
  int frame = 0;
  Slot* s = nullptr;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    s = &claim(avatar, operation);
    work = deep_copy(s->composition);
    frame = s->frame;
  }
  try {
    const auto t0 = std::chrono::steady_clock::now();
    Json own_pose_checks;
    Json detail = op(work, frame, own_pose_checks);
    const auto t1 = std::chrono::steady_clock::now();
    const body::BodyParams& params =
        frame < 0 ? work.body.params : s->sequence->frames.at(static_cast<size_t>(frame));
    Shown shown = compute_shown(*s->rig, work, params, frame < 0 ? own_pose_checks : Json());
    const auto t2 = std::chrono::steady_clock::now();
    log_verbose("dama view: ", operation, " ", std::chrono::duration<double>(t1 - t0).count(),
                " s, showing it ", std::chrono::duration<double>(t2 - t1).count(), " s");
    std::lock_guard<std::mutex> lock(mutex_);
    s->composition = std::move(work);
    update_revisions(*s, shown);
    s->shown = std::move(shown);
    s->frame = frame;
    ++s->version;
    for (auto it = s->hidden.begin(); it != s->hidden.end();) {
      it = s->composition.find(*it) < 0 ? s->hidden.erase(it) : std::next(it);
    }
    if (!detail.is_null()) {
      detail["operation"] = operation;
      s->history.push_back(detail);
    }
    s->busy = false;
    progress_->running = false;
    return state_locked(*s);
  } catch (...) {
    release(*s);
    throw;
  }
}

Json ViewerSession::reorder(int avatar, const std::vector<std::string>& order, bool refine) {
  return edit(avatar, "reorder", [&](avatar::LayeredAvatar& a, int&, Json& checks) {
    for (const auto& name : order) require_layer(a, name);
    compose::reorder_layers(a, order);
    const auto r = compose::restack_and_refine(a, *slot(avatar).rig,
                                               refine ? order : std::vector<std::string>{},
                                               options_.refine, options_.gap);
    checks = check_json(r.check);
    return Json{{"order", order}, {"refine", refine}, {"result", compose::to_json(r)}};
  });
}

Json ViewerSession::remove(int avatar, const std::string& layer) {
  return edit(avatar, "remove", [&](avatar::LayeredAvatar& a, int&, Json& checks) {
    require_layer(a, layer);
    compose::remove_layer(a, layer);
    const auto r =
        compose::restack_and_refine(a, *slot(avatar).rig, {}, options_.refine, options_.gap);
    checks = check_json(r.check);
    return Json{{"layer", layer}, {"result", compose::to_json(r)}};
  });
}

Json ViewerSession::transfer(int avatar, const Transfer& t) {
  avatar::LayeredAvatar source;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const Slot& from = slot(t.from);
    require_layer(from.composition, t.layer);
    source = deep_copy(from.composition);
  }
  return edit(avatar, "transfer", [&](avatar::LayeredAvatar& a, int&, Json& checks) {
    for (const auto& name : t.replace) require_layer(a, name);
    compose::require_same_topology(source, a, slot(t.from).path.string());
    compose::TransferOptions o;
    o.layer = t.layer;
    o.name = t.name;
    o.replace = t.replace;
    o.gap = options_.gap;
    o.refine = t.refine;
    o.refine_options = options_.refine;
    const auto r = compose::transfer_layer(source, a, *slot(avatar).rig, o);
    checks = check_json(r.report.check);
    return Json{{"from", slot(t.from).path.string()},
                {"layer", t.layer},
                {"name", r.name},
                {"refine", t.refine},
                {"result", compose::to_json(r.report)}};
  });
}

Json ViewerSession::show_frame(int avatar, int frame) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const Slot& s = slot(avatar);
    const int frames = s.sequence ? static_cast<int>(s.sequence->frames.size()) : 0;
    if (frame < -1 || frame >= frames) {
      throw RequestError(404, "no frame " + std::to_string(frame) + " (the motion has " +
                                  std::to_string(frames) + "; −1 is the avatar's own pose)");
    }
  }
  return edit(avatar, "frame", [&](avatar::LayeredAvatar&, int& shown_frame, Json&) {
    shown_frame = frame;
    return Json();  // not an edit: no history entry
  });
}

Json ViewerSession::save(int avatar, const fs::path& out) {
  if (out.empty()) throw RequestError(400, "save needs an output directory ('out')");
  for (const auto& s : slots_) {
    if (inside(out, s->path) || inside(s->path, out)) {
      throw RequestError(400, "will not write into or over an input avatar: " + out.string());
    }
  }
  if (fs::exists(out)) throw RequestError(409, out.string() + " exists; choose a new directory");
  avatar::LayeredAvatar copy;
  Json report;
  Slot* s = nullptr;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    s = &claim(avatar, "save");
    copy = deep_copy(s->composition);
    report = {{"operation", "view"}, {"avatar", s->path.string()}, {"history", s->history}};
  }
  try {
    compose::write_composed_avatar(out, copy, *s->rig, report, /*overwrite=*/false);
  } catch (...) {
    release(*s);
    throw;
  }
  release(*s);
  return {{"out", out.string()}, {"gaussians", copy.num_gaussians()}};
}

std::string ViewerSession::splats(int avatar, const std::string& layer) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const Slot& s = slot(avatar);
  if (layer == "full") {
    std::vector<int> visible;
    for (int i = 0; i < static_cast<int>(s.shown.avatar.layers.size()); ++i) {
      const auto& l = s.shown.avatar.layers[i];
      if (!s.hidden.count(l.name) && l.gaussians.size() > 0) visible.push_back(i);
    }
    if (visible.empty()) throw RequestError(404, "no visible layer has Gaussians");
    at::NoGradGuard no_grad;
    return io::splat_ply_bytes(splat_cloud(s.shown.avatar, s.shown.surface, visible));
  }
  const auto it = s.shown.ply.find(layer);
  if (it == s.shown.ply.end()) throw RequestError(404, "no layer named '" + layer + "'");
  return it->second;
}

std::vector<std::string> ViewerSession::mesh_files(int avatar) const {
  const fs::path dir = slot(avatar).path / "meshes";
  std::vector<std::string> names;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return names;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const auto ext = entry.path().extension().string();
    if (entry.is_symlink() || !entry.is_regular_file()) continue;
    if (ext == ".obj" || ext == ".ply" || ext == ".glb" || ext == ".json") {
      names.push_back(entry.path().filename().string());
    }
  }
  std::sort(names.begin(), names.end());
  return names;
}

fs::path ViewerSession::mesh_file(int avatar, const std::string& name) const {
  const auto names = mesh_files(avatar);
  if (std::find(names.begin(), names.end(), name) == names.end()) {
    throw RequestError(404, "no mesh file named '" + name + "'");
  }
  return slot(avatar).path / "meshes" / name;
}

}  // namespace dama::server
