#include "dama/synth/synth_body.h"

#include <ATen/ATen.h>

#include <cmath>

#include "dama/body/builtin.h"
#include "dama/body/skeleton.h"
#include "dama/core/error.h"
#include "dama/core/rng.h"
#include "dama/geometry/rotation.h"

namespace dama::synth {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// Sets the axis-angle of body joint `j` (1..21) in a (63) body_pose.
void set_joint(at::Tensor& body_pose, int64_t j, double x, double y, double z) {
  float* p = body_pose.data_ptr<float>() + 3 * (j - 1);
  p[0] += static_cast<float>(x);
  p[1] += static_cast<float>(y);
  p[2] += static_cast<float>(z);
}

// R(noise) · R(aa) for one (3) axis-angle.
at::Tensor perturb_rotation(const at::Tensor& aa, double sigma_rad, Rng& rng) {
  const double ax = rng.normal(), ay = rng.normal(), az = rng.normal();
  const double n = std::sqrt(ax * ax + ay * ay + az * az) + 1e-12;
  const double angle = std::abs(rng.normal(0, sigma_rad));
  const at::Tensor noise =
      at::tensor({static_cast<float>(ax / n * angle), static_cast<float>(ay / n * angle),
                  static_cast<float>(az / n * angle)},
                 at::kFloat);
  const at::Tensor r = at::matmul(geometry::axis_angle_to_matrix(noise),
                                  geometry::axis_angle_to_matrix(aa.to(at::kFloat)));
  return geometry::matrix_to_axis_angle(r).contiguous();
}

}  // namespace

body::BodyParams subject_body_params(const SubjectSpec& s) {
  using namespace body;
  BodyParams p;
  p.betas = at::tensor({static_cast<float>(s.height), static_cast<float>(s.girth),
                        static_cast<float>(0.8 * s.shoulders), static_cast<float>(0.8 * s.hips)},
                       at::kFloat);
  at::Tensor pose = at::zeros({63}, at::kFloat);
  const double arm = s.arm_down_deg * kDeg, elbow = s.elbow_bend_deg * kDeg;
  const double leg = s.leg_spread_deg * kDeg, knee = s.knee_bend_deg * kDeg;
  // Left is +x. Arms down from the T-pose about z, forearms forward about the arm's y axis,
  // legs apart about z, knees bent backwards about x.
  set_joint(pose, kLeftShoulder, 0, 0, -arm);
  set_joint(pose, kRightShoulder, 0, 0, arm);
  set_joint(pose, kLeftElbow, 0, -elbow, 0);
  set_joint(pose, kRightElbow, 0, elbow, 0);
  set_joint(pose, kLeftHip, 0, 0, leg);
  set_joint(pose, kRightHip, 0, 0, -leg);
  set_joint(pose, kLeftKnee, knee, 0, 0);
  set_joint(pose, kRightKnee, knee, 0, 0);
  for (int64_t j = 1; j <= 21 && static_cast<std::size_t>(3 * j) <= s.jitter_deg.size(); ++j) {
    const std::size_t k = static_cast<std::size_t>(3 * (j - 1));
    set_joint(pose, j, s.jitter_deg[k] * kDeg, s.jitter_deg[k + 1] * kDeg,
              s.jitter_deg[k + 2] * kDeg);
  }
  p.body_pose = pose;
  p.global_orient = at::tensor({0.f, static_cast<float>(s.yaw_deg * kDeg), 0.f}, at::kFloat);
  return p;
}

BodySurface body_surface(const body::BodyModel& model, const body::BodyParams& params) {
  BodySurface s;
  const body::PosedBody posed = model.pose(params);
  s.rest_vertices = model.shaped_vertices(params).contiguous();
  s.posed_vertices = posed.vertices.contiguous();
  s.faces = model.faces();
  s.weights = model.skinning_weights();
  s.rest_joints = model.rest_joints(params).contiguous();
  return s;
}

body::BodyParams fitted_body_params(const body::BodyParams& truth, const body::BodyModel& model,
                                    const FitNoise& noise, std::uint64_t seed) {
  require(noise.rotation_deg >= 0 && noise.shape >= 0 && noise.translation >= 0, "--fit-noise",
          "fitting noise must not be negative");
  body::BodyParams fit = truth;
  fit.betas = truth.betas.clone();
  fit.body_pose = truth.body_pose.clone();
  fit.global_orient = truth.global_orient.clone();
  fit.transl = truth.transl.clone();
  Rng rng = Rng(seed).derive(0xf17);
  const double sigma = noise.rotation_deg * kDeg;
  if (sigma > 0) {
    fit.global_orient = perturb_rotation(truth.global_orient, sigma, rng);
    for (int64_t j = 0; j < 21; ++j) {
      fit.body_pose.narrow(0, 3 * j, 3)
          .copy_(perturb_rotation(truth.body_pose.narrow(0, 3 * j, 3), sigma, rng));
    }
  }
  if (noise.shape > 0) {
    require(model.name().rfind("builtin", 0) == 0, "synth",
            "shape fitting noise is defined for the built-in body only");
    // Relative errors of the physical quantities behind the built-in betas.
    const at::Tensor joints = model.rest_joints(truth);
    auto width = [&](int64_t a, int64_t b) {
      return (joints[a] - joints[b]).norm().item<double>();
    };
    const double stature = body::builtin_neutral_stature() + 0.1 * truth.betas[0].item<double>();
    const double girth = 1.0 + 0.1 * truth.betas[1].item<double>();
    const double steps[4] = {stature / 0.1, girth / 0.1,
                             width(body::kLeftShoulder, body::kRightShoulder) / 0.05,
                             width(body::kLeftHip, body::kRightHip) / 0.05};
    float* b = fit.betas.data_ptr<float>();
    for (int k = 0; k < 4 && k < fit.betas.numel(); ++k) {
      b[k] += static_cast<float>(rng.normal(0, noise.shape) * steps[k]);
    }
  }
  if (noise.translation > 0) {
    float* t = fit.transl.data_ptr<float>();
    for (int k = 0; k < 3; ++k) t[k] += static_cast<float>(rng.normal(0, noise.translation));
  }
  return fit;
}

}  // namespace dama::synth
