#pragma once
// A small dressed avatar built in code on the built-in body (about 5000 faces): skin on every
// face, an "upper" garment over the torso and upper arms, an "outer" one over the chest and a
// "lower" one over the hips and thighs (overlapping the upper at the waist), with random
// anchored parameters, restacked. Header-only: each test executable links its own module.
#include <torch/torch.h>

#include <functional>
#include <string>

#include "dama/avatar/layered_avatar.h"
#include "dama/body/builtin.h"
#include "dama/core/labels.h"

namespace dama::test {

inline const model::BodyRig& small_rig() {
  static const model::BodyRig rig =
      model::make_body_rig(body::make_builtin_body({.target_faces = 5000}), 0);
  return rig;
}

// Faces whose rest centre (x, y) satisfies `keep`.
inline at::Tensor faces_where(const model::PosedRig& rest,
                              const std::function<bool(float, float)>& keep) {
  const auto c = rest.surface.face_centres.contiguous();
  const float* p = c.data_ptr<float>();
  std::vector<std::int64_t> ids;
  for (std::int64_t f = 0; f < c.size(0); ++f) {
    if (keep(p[3 * f], p[3 * f + 1])) ids.push_back(f);
  }
  return torch::tensor(ids, torch::kLong);
}

inline avatar::Layer random_layer(const std::string& name, int label, const at::Tensor& faces,
                                  const model::PosedRig& rest, int copies, std::uint64_t seed) {
  model::InitOptions o;
  o.copies_per_face = copies;
  avatar::Layer l{name, label,
                  model::init_on_faces(faces, rest.surface, rest.face_half_extents, o)};
  torch::manual_seed(seed);
  auto& g = l.gaussians;
  g.offset_raw = torch::rand({g.size()}) * 3.5f - 9;  // softplus: 0.1 to 4 mm
  g.bary_logits = torch::randn({g.size(), 3});
  g.features = torch::rand({g.size(), 3});
  return l;
}

// layers: any of "skin", "lower", "upper", "outer", in this stacking order.
inline avatar::LayeredAvatar dressed_avatar(const std::vector<std::string>& layers = {
                                                "skin", "upper", "outer"}) {
  avatar::LayeredAvatar a;
  a.body.builtin_faces = 5000;
  const model::PosedRig rest = model::pose_rig(small_rig(), a.body.params);
  for (const auto& name : layers) {
    if (name == "skin") {
      const auto all = torch::arange(small_rig().fine.num_faces(), torch::kLong);
      a.layers.push_back(random_layer("skin", kSkin, all, rest, 1, 1));
    } else if (name == "upper") {
      a.layers.push_back(random_layer(
          "upper", kUpper, faces_where(rest, [](float, float y) { return y > 0.0f && y < 0.55f; }),
          rest, 4, 2));
    } else if (name == "outer") {
      a.layers.push_back(random_layer(
          "outer", kOuter,
          faces_where(rest,
                      [](float x, float y) { return y > 0.2f && y < 0.5f && std::abs(x) < 0.3f; }),
          rest, 4, 3));
    } else if (name == "lower") {
      a.layers.push_back(random_layer(
          "lower", kLower, faces_where(rest, [](float, float y) { return y > -0.6f && y < 0.1f; }),
          rest, 4, 4));
    }
  }
  avatar::restack(a, rest.surface);
  return a;
}

}  // namespace dama::test
