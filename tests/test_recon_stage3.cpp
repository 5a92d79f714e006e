// Stage 3 on a scene with a known answer: a sphere "body" whose upper half wears a garment 3 cm
// off it (skin below). The garment must reach its surface within the test preset, and with the
// garment removed the skin must still cover the whole body.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <set>
#include <utility>

#include "dama/avatar/avatar_render.h"
#include "dama/core/labels.h"
#include "dama/eval/offset_error.h"
#include "dama/geometry/camera.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/primitives.h"
#include "dama/recon/config.h"
#include "dama/recon/stage_common.h"
#include "dama/recon/stages.h"
#include "dama/recon/visual_hull.h"
#include "dama/render/mesh_renderer.h"
#include "dama/render/rasterize.h"
#include "support/test_support.h"

using namespace dama;

namespace {

constexpr double kBodyRadius = 0.25, kGarmentRadius = 0.28;

model::PosedRig sphere_rig() {
  const auto m = geometry::make_icosphere(4, kBodyRadius);
  model::PosedRig r;
  r.surface.vertices = m.vertices;
  r.surface.faces = m.faces;
  r.surface.vertex_normals = m.vertex_normals();
  const auto frames = m.face_frames();
  r.surface.face_quats = frames.quats;
  r.surface.face_centres = frames.centres;
  r.face_half_extents = frames.scales;
  // The chord of a face lies inside the sphere by at most its sagitta (< 1 mm here).
  r.surface.delta_min = torch::full({m.num_faces()}, 1e-3f);
  r.coarse_vertices = m.vertices;
  r.coarse_faces = m.faces;
  return r;
}

// The cap of the garment sphere above the equator (an open surface).
geometry::TriMesh garment_cap() {
  const auto m = geometry::make_icosphere(5, kGarmentRadius);
  const auto keep = (m.face_centres().select(1, 1) > 0).nonzero().view(-1);
  return {m.vertices, m.faces.index_select(0, keep)};
}

std::vector<geometry::Camera> cameras(int count, int res) {
  std::vector<geometry::Camera> out;
  for (int i = 0; i < count; ++i) {
    const double az = 2.399963 * i, el = (-50.0 + 100.0 * (i + 0.5) / count) * M_PI / 180;
    const geometry::Vec3 eye{1.1 * std::cos(el) * std::sin(az), 1.1 * std::sin(el),
                             1.1 * std::cos(el) * std::cos(az)};
    out.push_back(
        geometry::look_at(eye, {0, 0, 0}, {0, 1, 0}, 45.0, res, res, "view_" + std::to_string(i)));
  }
  return out;
}

// The body's lower half as skin (a sphere of skin_radius) and the garment cap, rendered with
// their labels.
recon::TrainingData render_scene(const model::PosedRig& rig, const geometry::TriMesh& cap,
                                 double skin_radius) {
  const auto& s = rig.surface;
  const auto lower = (s.face_centres.select(1, 1) <= 0).nonzero().view(-1);
  const auto skin_faces = s.faces.index_select(0, lower);
  render::MeshRenderInput mesh;
  const auto nv = s.vertices.size(0);
  mesh.vertices = torch::cat({s.vertices * (skin_radius / kBodyRadius), cap.vertices});
  mesh.faces = torch::cat({skin_faces, cap.faces + nv});
  // Skin in one colour, the garment in stripes (something for the colours to fit).
  const auto y = cap.vertices.select(1, 1);
  const auto stripes = torch::stack(
      {0.45 + 0.35 * torch::sin(40 * y), 0.3 + 0.0 * y, 0.55 - 0.3 * torch::sin(40 * y)}, 1);
  mesh.vertex_colors =
      torch::cat({torch::tensor({0.85f, 0.65f, 0.55f}).repeat({nv, 1}), stripes.to(torch::kFloat)});
  mesh.face_labels = torch::cat({torch::full({skin_faces.size(0)}, kSkin, torch::kLong),
                                 torch::full({cap.num_faces()}, kUpper, torch::kLong)});
  render::MeshRenderSettings rs;
  rs.supersample = 2;
  rs.background = {1.f, 1.f, 1.f};
  recon::TrainingData data;
  data.rig_radius = 1.1;
  for (const auto& cam : cameras(16, 128)) {
    const auto r = render::render_mesh(mesh, cam, rs);
    recon::View v{cam, r.rgb, r.labels.to(torch::kLong), r.alpha, at::Tensor()};
    v.covered = recon::covered_labels(v);  // as a loaded training view has it
    data.train.push_back(std::move(v));
  }
  return data;
}

struct Fit {
  avatar::LayeredAvatar avatar;
  double garment_median_mm = 0;
  double skin_median_mm = 0;  // offset error of the skin below the equator
  double train_l1 = 0;        // mean |render − image| over the training views
};

Fit fit(const recon::Stage3Config& cfg, double skin_radius = kBodyRadius,
        at::Device device = at::kCPU) {
  const model::PosedRig rig = sphere_rig();
  const auto cap = garment_cap();
  const recon::TrainingData data = render_scene(rig, cap, skin_radius);
  test::TempDir dir("dama_stage3");
  const recon::Checkpointer checkpoints(dir.path(), false);
  recon::StageContext ctx;
  ctx.data = &data;
  ctx.posed = rig;
  ctx.canonical = rig;
  ctx.checkpoints = &checkpoints;
  recon::place_loops_on(ctx, device);
  recon::LiftedLabels lifted;
  const auto nf = rig.surface.faces.size(0);
  lifted.gaussians =
      model::init_on_faces(torch::arange(nf, torch::kLong), rig.surface, rig.face_half_extents, {});
  lifted.face_labels =
      torch::where(rig.surface.face_centres.select(1, 1) > 0,
                   torch::full({nf}, kUpper, torch::kLong), torch::full({nf}, kSkin, torch::kLong));
  Fit out;
  out.avatar = recon::fit_layers(ctx, cfg, lifted);
  const int upper = out.avatar.find("upper");
  EXPECT_GE(upper, 0);
  const geometry::MeshDistance truth(cap.vertices, cap.faces);
  const auto e = eval::offset_error(out.avatar.layers[upper].gaussians, rig.surface, truth);
  EXPECT_GT(e.measured, e.gaussians * 9 / 10);
  out.garment_median_mm = e.median_abs_mm;
  const auto lower = (rig.surface.face_centres.select(1, 1) <= 0).nonzero().view(-1);
  const geometry::MeshDistance skin_truth(rig.surface.vertices * (skin_radius / kBodyRadius),
                                          rig.surface.faces.index_select(0, lower));
  const auto es = eval::offset_error(out.avatar.layers[out.avatar.find("skin")].gaussians,
                                     rig.surface, skin_truth);
  out.skin_median_mm = es.median_abs_mm;
  for (const auto& v : data.train) {
    const auto r = avatar::render_avatar(out.avatar, rig.surface, v.camera);
    out.train_l1 += (r.rgb - v.rgb).abs().mean().item<double>() / data.train.size();
  }
  std::printf(
      "garment offset error median %.2f mm, p90 %.2f mm (height %.1f, truth %.1f); training-view "
      "L1 %.5f\n",
      e.median_abs_mm, e.p90_abs_mm, e.median_height_mm, e.median_truth_mm, out.train_l1);
  return out;
}

// Pixels inside the body's silhouette (eroded by a pixel) that the avatar leaves uncovered.
std::int64_t holes_without(const avatar::LayeredAvatar& full, const std::string& removed) {
  avatar::LayeredAvatar a = full;
  a.layers.erase(a.layers.begin() + a.find(removed));
  const model::PosedRig rig = sphere_rig();
  std::int64_t holes = 0;
  for (const auto& cam : cameras(6, 160)) {
    const auto r = avatar::render_avatar(a, rig.surface, cam);
    render::MeshRenderInput body;
    body.vertices = rig.surface.vertices;
    body.faces = rig.surface.faces;
    const auto inside = (render::render_mesh(body, cam).face_id >= 0).to(torch::kFloat);
    const auto eroded = -torch::max_pool2d(-inside.view({1, 1, cam.height, cam.width}), 3, 1, 1)
                             .view({cam.height, cam.width});
    holes += ((eroded > 0.5) & (r.alpha.squeeze(2) < 0.5)).sum().item<std::int64_t>();
  }
  return holes;
}

}  // namespace

TEST(Stage3, GarmentReachesItsSurfaceAndLeavesNoHoleWhenRemoved) {
  const recon::Stage3Config cfg = recon::preset_config("test").stage3;
  const Fit f = fit(cfg);
  EXPECT_LE(f.garment_median_mm, 3.0);
  EXPECT_EQ(holes_without(f.avatar, "upper"), 0);
}

TEST(Stage3, OnACudaDeviceTheFitIsTheCpuFitAndComesBackToTheCpu) {
  if (!render::cuda_kernels_built() || !torch::cuda::is_available())
    GTEST_SKIP() << "no CUDA device (this build's kernels or libtorch lack one)";
  const recon::Stage3Config cfg = recon::preset_config("test").stage3;
  const Fit cpu = fit(cfg);
  const Fit cuda = fit(cfg, kBodyRadius, at::Device(at::kCUDA, 0));
  for (const auto& layer : cuda.avatar.layers) {
    EXPECT_TRUE(layer.gaussians.face_id.is_cpu()) << layer.name;
    EXPECT_TRUE(layer.gaussians.features.is_cpu()) << layer.name;
    EXPECT_FALSE(layer.gaussians.offset_raw.requires_grad()) << layer.name;
  }
  // Float sums in another order, over a few hundred steps: the same fit within noise.
  EXPECT_NEAR(cuda.garment_median_mm, cpu.garment_median_mm, 0.5);
  EXPECT_NEAR(cuda.train_l1, cpu.train_l1, 0.1 * cpu.train_l1);
}

TEST(Stage3, JointColoursLowerTheColourErrorOfTheComposite) {
  recon::Stage3Config cfg = recon::preset_config("test").stage3;
  const Fit with = fit(cfg);
  cfg.joint_colors = false;
  const Fit without = fit(cfg);
  EXPECT_LT(with.train_l1, 0.97 * without.train_l1);
}

TEST(Stage3, WithoutTheRecipeTheGarmentStaysOnTheBodyAndRemovingItLeavesAHole) {
  // The controls of the test above: they show that it can fail.
  recon::Stage3Config cfg = recon::preset_config("test").stage3;
  cfg.init_offsets_from_hull = false;
  cfg.decay_position = true;
  cfg.skin_under_garments = false;
  const Fit f = fit(cfg);
  EXPECT_GE(f.garment_median_mm, 20.0);
  EXPECT_GT(holes_without(f.avatar, "upper"), 1000);
}

TEST(Stage3, WithSkinFromHullASkinStandingOffTheBodyIsReached) {
  // A fitted body 12 mm inside the subject's skin: the skin layer reaches it only when it too
  // starts at the visual hull.
  recon::Stage3Config cfg = recon::preset_config("test").stage3;
  const double skin_radius = kBodyRadius + 0.012;
  const Fit on_body = fit(cfg, skin_radius);
  cfg.skin_from_hull = true;
  const Fit from_hull = fit(cfg, skin_radius);
  std::printf("skin offset error median: from the body %.2f mm, from the hull %.2f mm\n",
              on_body.skin_median_mm, from_hull.skin_median_mm);
  EXPECT_GE(on_body.skin_median_mm, 8.0);
  EXPECT_LE(from_hull.skin_median_mm, 3.0);
}

TEST(Stage3, LoopDrawsAreWhatEachIterationWouldDraw) {
  const model::PosedRig rig = sphere_rig();
  const recon::TrainingData data = render_scene(rig, garment_cap(), kBodyRadius);
  recon::StageContext ctx;
  ctx.data = &data;
  ctx.posed = rig;
  ctx.canonical = rig;
  ctx.seed = 11;
  recon::place_loops_on(ctx, at::kCPU);
  const recon::LoopDraws draws = recon::draw_iterations(ctx, 300, 5, 40, 3);
  ASSERT_EQ(draws.views.size(), 35u);
  EXPECT_EQ(draws.values.sizes(), (std::vector<int64_t>{35, 3}));
  std::set<const recon::View*> seen;
  for (int it = 5; it < 40; ++it) {
    Rng rng = recon::iteration_rng(ctx.seed, 300, it);
    const recon::View& view = recon::draw_training_view(ctx, rng);
    EXPECT_EQ(&draws.view(it), &view) << it;
    EXPECT_TRUE(at::equal(draws.values_at(it), recon::random_vector(rng, 3))) << it;
    seen.insert(&view);
  }
  EXPECT_GT(seen.size(), 1u);
}

TEST(VisualHull, NormalRaysLeaveTheHullAtTheGarment) {
  const model::PosedRig rig = sphere_rig();
  const recon::TrainingData data = render_scene(rig, garment_cap(), kBodyRadius);
  const auto& s = rig.surface;
  const geometry::MeshDistance body(s.vertices, s.faces);
  const auto upper = (s.face_centres.select(1, 1) > 0.05).nonzero().view(-1);
  const auto origins = s.face_centres.index_select(0, upper);
  const auto normals = torch::nn::functional::normalize(
      origins, torch::nn::functional::NormalizeFuncOptions().dim(1));
  const auto h = recon::hull_heights(data.train, origins, normals, body);
  // The truth along each ray from a chord point: |o + t n| = R.
  const auto on = (origins * normals).sum(1), oo = (origins * origins).sum(1);
  const auto t = -on + torch::sqrt(on * on - oo + kGarmentRadius * kGarmentRadius);
  const auto err = (h - t).abs();
  std::printf("hull height error median %.2f mm, max %.2f mm\n", err.median().item<double>() * 1000,
              err.max().item<double>() * 1000);
  EXPECT_LT(err.median().item<double>(), 0.003);
  EXPECT_LT(err.max().item<double>(), 0.012);  // near the poles the views carve less
  // Inside the body's clearance rule: rays through the skin-only lower half stop at the hull of
  // the body itself.
  const auto lower = (s.face_centres.select(1, 1) < -0.1).nonzero().view(-1);
  const auto lo = s.face_centres.index_select(0, lower);
  const auto hl = recon::hull_heights(
      data.train, lo,
      torch::nn::functional::normalize(lo, torch::nn::functional::NormalizeFuncOptions().dim(1)),
      body);
  EXPECT_LT(hl.median().item<double>(), 0.004);
}
