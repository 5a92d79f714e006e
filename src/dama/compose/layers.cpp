#include "dama/compose/layers.h"

#include <algorithm>
#include <set>

#include "dama/avatar/avatar_render.h"
#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/labels.h"

namespace fs = std::filesystem;

namespace dama::compose {
namespace {

int rank_of(int label) {
  const auto& order = default_layer_order();
  const auto it = std::find(order.begin(), order.end(), label);
  return it == order.end() ? static_cast<int>(order.size()) : static_cast<int>(it - order.begin());
}

std::string layer_list(const avatar::LayeredAvatar& a) {
  std::string s;
  for (const auto& l : a.layers) s += (s.empty() ? "" : ",") + l.name;
  return s.empty() ? "(none)" : s;
}

int index_of(const avatar::LayeredAvatar& a, const std::string& name) {
  const int i = a.find(name);
  if (i < 0) {
    throw Error("layers", "no layer '" + name + "' (the avatar has " + layer_list(a) + ")");
  }
  return i;
}

}  // namespace

void require_same_topology(const avatar::LayeredAvatar& a, const avatar::LayeredAvatar& b,
                           const std::string& source) {
  const auto& x = a.body;
  const auto& y = b.body;
  require(x.model == y.model, source,
          "the avatars use different body models (" + x.model + " and " + y.model + ")");
  require(x.subdivide == y.subdivide, source, "the avatars anchor to different subdivision levels");
  if (x.model == "builtin") {
    require(x.builtin_faces == y.builtin_faces, source,
            "the avatars use built-in bodies of different face counts");
  } else {
    require(fs::path(x.model_path).filename() == fs::path(y.model_path).filename() &&
                x.gender == y.gender,
            source, "the avatars use different SMPL-X model files");
  }
}

std::string unique_layer_name(const avatar::LayeredAvatar& avatar, const std::string& base) {
  if (avatar.find(base) < 0) return base;
  for (int k = 2;; ++k) {
    std::string name = base + "_" + std::to_string(k);
    if (avatar.find(name) < 0) return name;
  }
}

int default_position(const avatar::LayeredAvatar& avatar, int label) {
  int position = 0;
  for (int i = 0; i < static_cast<int>(avatar.layers.size()); ++i) {
    if (rank_of(avatar.layers[i].label) <= rank_of(label)) position = i + 1;
  }
  return position;
}

int insert_layer(avatar::LayeredAvatar& avatar, avatar::Layer layer, int position) {
  if (position < 0) position = default_position(avatar, layer.label);
  require(position <= static_cast<int>(avatar.layers.size()), "layers",
          "insert position " + std::to_string(position) + " is past the last layer");
  require(avatar.find(layer.name) < 0, "layers", "a layer named '" + layer.name + "' exists");
  avatar.layers.insert(avatar.layers.begin() + position, std::move(layer));
  return position;
}

void reorder_layers(avatar::LayeredAvatar& avatar, const std::vector<std::string>& order) {
  std::vector<int> slots;
  std::set<std::string> seen;
  for (const auto& name : order) {
    require(seen.insert(name).second, "--order", "layer '" + name + "' is named twice");
    slots.push_back(index_of(avatar, name));
  }
  std::vector<int> sorted = slots;
  std::sort(sorted.begin(), sorted.end());
  std::vector<avatar::Layer> layers = avatar.layers;
  for (std::size_t k = 0; k < slots.size(); ++k) layers[sorted[k]] = avatar.layers[slots[k]];
  avatar.layers = std::move(layers);
}

model::AnchoredGaussians copy_gaussians(const model::AnchoredGaussians& g) {
  model::AnchoredGaussians c = g;
  for (at::Tensor* t : {&c.face_id, &c.bary_logits, &c.offset_raw, &c.offset_base, &c.local_xyz,
                        &c.rot_rel, &c.log_scale, &c.opacity_logit, &c.features}) {
    if (t->defined()) *t = t->detach().clone();
  }
  return c;
}

void remove_layer(avatar::LayeredAvatar& avatar, const std::string& name) {
  const int i = index_of(avatar, name);
  require(avatar.layers.size() > 1, "--remove",
          "'" + name + "' is the avatar's last layer; an avatar keeps at least one");
  avatar.layers.erase(avatar.layers.begin() + i);
}

std::vector<std::string> split_names(const std::string& text) {
  std::vector<std::string> out(1);
  for (char c : text) {
    if (c == ',') {
      out.emplace_back();
    } else if (c != ' ') {
      out.back() += c;
    }
  }
  out.erase(std::remove(out.begin(), out.end(), std::string()), out.end());
  return out;
}

void write_composed_avatar(const fs::path& out, const avatar::LayeredAvatar& avatar,
                           const model::BodyRig& rig, const Json& report, bool overwrite) {
  write_folder_atomic(out, overwrite, [&](const fs::path& tmp) {
    avatar::save_avatar(tmp, avatar);
    avatar::export_splats(avatar, model::pose_rig(rig, avatar.body.params).surface,
                          tmp / "export" / "posed");
    avatar::export_splats(avatar,
                          model::pose_rig(rig, body::canonical_params(avatar.body.params)).surface,
                          tmp / "export" / "canonical");
    write_json(tmp / "compose.json", report);
  });
}

}  // namespace dama::compose
