#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <map>

#include "dama/core/error.h"
#include "dama/geometry/trimesh.h"
#include "dama/model/anchored.h"
#include "dama/model/fused_anchor.h"
#include "dama/model/min_offset.h"
#include "dama/render/rasterize.h"
#include "support/test_support.h"

using namespace dama;
using model::AnchoredGaussians;
using model::AnchorSurface;
using model::MeanParam;

namespace {

// Icosphere with radial bumps: a closed mesh with convex and concave regions.
geometry::TriMesh bumpy_sphere(int levels, double bump, at::ScalarType dtype = at::kFloat) {
  const double t = (1 + std::sqrt(5.0)) / 2;
  std::vector<std::array<double, 3>> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                          {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                          {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  std::vector<std::array<std::int64_t, 3>> f = {
      {0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
      {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
      {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<std::int64_t, std::int64_t>, std::int64_t> mid;
    auto midpoint = [&](std::int64_t a, std::int64_t b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back({(v[a][0] + v[b][0]) / 2, (v[a][1] + v[b][1]) / 2, (v[a][2] + v[b][2]) / 2});
      return mid[key] = static_cast<std::int64_t>(v.size()) - 1;
    };
    std::vector<std::array<std::int64_t, 3>> next;
    for (auto [a, b, c] : f) {
      const auto ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
      next.insert(next.end(), {{a, ab, ca}, {b, bc, ab}, {c, ca, bc}, {ab, bc, ca}});
    }
    f = next;
  }
  std::vector<double> flat;
  for (auto p : v) {
    const double r = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    const double scale = 0.3 * (1 + bump * std::sin(5 * p[0] / r) * std::cos(4 * p[1] / r)) / r;
    flat.insert(flat.end(), {p[0] * scale, p[1] * scale, p[2] * scale});
  }
  std::vector<std::int64_t> ff;
  for (auto [a, b, c] : f) ff.insert(ff.end(), {a, b, c});
  return {torch::tensor(flat, at::kDouble).view({-1, 3}).to(dtype),
          torch::tensor(ff).view({-1, 3})};
}

AnchorSurface surface_of(const geometry::TriMesh& mesh, bool with_delta_min) {
  AnchorSurface s;
  s.vertices = mesh.vertices;
  s.faces = mesh.faces;
  s.vertex_normals = mesh.vertex_normals();
  const auto frames = mesh.face_frames();
  s.face_quats = frames.quats;
  s.face_centres = frames.centres;
  if (with_delta_min) {
    const auto topo =
        model::make_offset_bound_topology(mesh.faces, mesh.faces, at::arange(mesh.num_faces()));
    s.delta_min = model::min_offsets(topo, mesh.vertices.to(at::kFloat),
                                     s.vertex_normals.to(at::kFloat), mesh.vertices.to(at::kFloat))
                      .to(mesh.vertices.scalar_type());
  } else {
    s.delta_min = at::zeros({mesh.num_faces()}, mesh.vertices.options());
  }
  return s;
}

AnchoredGaussians random_gaussians(const AnchorSurface& s, std::int64_t n, std::uint64_t seed) {
  torch::manual_seed(seed);
  const auto opts = s.vertices.options();
  AnchoredGaussians g;
  g.face_id = torch::randint(s.faces.size(0), {n}, at::kLong);
  g.bary_logits = 2 * torch::randn({n, 3}, opts);
  g.offset_raw = -10 + 7 * torch::rand({n}, opts);  // δ from ~0.05 mm to ~5 cm
  g.offset_base = torch::zeros({n}, opts);
  g.rot_rel = torch::randn({n, 4}, opts);
  g.log_scale = torch::randn({n, 2}, opts) - 4;
  g.opacity_logit = torch::randn({n}, opts);
  g.features = torch::rand({n, 3}, opts);
  return g;
}

// The paper's metric by brute force: signed distance to the plane of the nearest face centre.
at::Tensor paper_signed_distance(const at::Tensor& points, const geometry::TriMesh& body) {
  const auto c = body.face_centres().to(at::kDouble), n = body.face_normals().to(at::kDouble);
  const auto p = points.to(at::kDouble);
  const auto nearest = torch::cdist(p, c).argmin(1);
  return ((p - c.index_select(0, nearest)) * n.index_select(0, nearest)).sum(1);
}

}  // namespace

TEST(Anchored, BarycentricsAreAConvexCombinationAndOffsetsExceedTheBound) {
  const auto mesh = bumpy_sphere(2, 0.15);
  const auto s = surface_of(mesh, true);
  const auto g = random_gaussians(s, 500, 1);
  const auto b = model::barycentrics(g);
  EXPECT_LT((b.sum(1) - 1).abs().max().item<double>(), 1e-6);
  EXPECT_GE(b.min().item<double>(), 0.0);
  const auto delta = model::offsets(g, s);
  EXPECT_TRUE((delta > s.delta_min.index_select(0, g.face_id)).all().item<bool>());
  EXPECT_TRUE((delta > 0).all().item<bool>());
}

TEST(Anchored, MeanLiesOnItsFacesNormalPrism) {
  const auto mesh = bumpy_sphere(2, 0.15, at::kDouble);
  const auto s = surface_of(mesh, true);
  const auto g = random_gaussians(s, 300, 2);
  const auto mu = model::means(g, s);
  const auto base = mu - model::offsets(g, s).unsqueeze(1) * model::interpolated_normals(g, s);
  // The foot point lies in the face's triangle: its barycentrics (solved independently) are ≥ 0.
  const auto f = s.faces.index_select(0, g.face_id);
  const auto a = s.vertices.index_select(0, f.select(1, 0)),
             bb = s.vertices.index_select(0, f.select(1, 1)),
             c = s.vertices.index_select(0, f.select(1, 2));
  const auto area = torch::cross(bb - a, c - a, 1);
  const auto l0 = (torch::cross(c - bb, base - bb, 1) * area).sum(1) / (area * area).sum(1);
  const auto l1 = (torch::cross(a - c, base - c, 1) * area).sum(1) / (area * area).sum(1);
  const auto l2 = 1 - l0 - l1;
  EXPECT_GE(torch::stack({l0, l1, l2}).min().item<double>(), -1e-9);
  const auto height = ((base - a) * area).sum(1) / area.norm(2, 1);
  EXPECT_LT(height.abs().max().item<double>(), 1e-9);  // in the face's plane
  EXPECT_LT((torch::stack({l0, l1, l2}, 1) - model::barycentrics(g)).abs().max().item<double>(),
            1e-9);
}

TEST(Anchored, NormalsOfFoldedFacesAreTiltedOutOfTheirPlane) {
  const auto mesh = bumpy_sphere(2, 0.15, at::kDouble);
  auto s = surface_of(mesh, false);
  const auto face_n = mesh.face_normals();
  // Fold face 0: its corners' normals lean under it, so their blend points into the body.
  const auto corners = s.faces[0];
  const auto tangent = (s.vertices[corners[1]] - s.vertices[corners[0]]);
  const auto t = tangent / tangent.norm();
  const auto down = -0.3 * face_n[0];
  s.vertex_normals = s.vertex_normals.clone();
  s.vertex_normals[corners[0]] = (t + down) / (t + down).norm();
  s.vertex_normals[corners[1]] = (-t + down) / (-t + down).norm();
  s.vertex_normals[corners[2]] = (t + down) / (t + down).norm();
  auto g = random_gaussians(s, 400, 5);
  g.face_id.slice(0, 0, 100).fill_(0);
  const auto n = model::interpolated_normals(g, s);
  const auto fn = face_n.index_select(0, g.face_id);
  const auto elevation = (n * fn).sum(1);
  const double tau = model::kMinNormalElevation;
  EXPECT_GE(elevation.min().item<double>(), 0.98 * tau);
  EXPECT_LT((n.norm(2, 1) - 1).abs().max().item<double>(), 1e-9);
  // Where the plain blend already rises above the threshold it is the result, bit for bit.
  const auto f = s.faces.index_select(0, g.face_id);
  const auto b = model::barycentrics(g);
  auto blend = torch::zeros_like(n);
  for (int k = 0; k < 3; ++k) {
    blend += b.select(1, k).unsqueeze(1) * s.vertex_normals.index_select(0, f.select(1, k));
  }
  blend = blend / blend.norm(2, 1, true);
  const auto plain = (blend * fn).sum(1) >= tau;
  EXPECT_LT((blend - n).index({plain}).abs().max().item<double>(), 1e-12);
  EXPECT_GT(plain.sum().item<std::int64_t>(), 250);
  // Face 0's Gaussians were folded under it, and now rise with their offsets.
  EXPECT_TRUE(((blend * fn).sum(1).slice(0, 0, 100) < 0).all().item<bool>());
  const auto height = ((model::means(g, s) - model::surface_points(g, s)) * fn).sum(1);
  EXPECT_TRUE((height > 0).all().item<bool>());
}

TEST(Anchored, FreshGaussiansLieInTheirFacePlaneWithTheFaceFrame) {
  const auto mesh = bumpy_sphere(1, 0.0);
  const auto s = surface_of(mesh, true);
  model::InitOptions o;
  o.copies_per_face = 4;
  const auto frames = mesh.face_frames();
  const auto g = model::init_on_faces(at::arange(mesh.num_faces()), s, frames.scales, o);
  ASSERT_EQ(g.size(), 4 * mesh.num_faces());
  const auto w = model::to_world(g, s);
  EXPECT_LT((w.quats - s.face_quats.index_select(0, g.face_id)).abs().max().item<double>(), 1e-6);
  // Copies of one face start at distinct points.
  const auto m = w.means.view({mesh.num_faces(), 4, 3});
  EXPECT_GT((m.select(1, 0) - m.select(1, 1)).norm(2, 1).min().item<double>(), 1e-4);
  EXPECT_NEAR(w.opacities.mean().item<double>(), 0.999, 1e-5);
}

TEST(Anchored, MinOffsetRemovesPenetrationUnderThePapersMetric) {
  const auto mesh = bumpy_sphere(3, 0.2);
  auto g = random_gaussians(surface_of(mesh, true), 4000, 3);
  g.offset_raw.fill_(-20);  // δ ≈ δ_min: the hardest case
  const auto with_bound = paper_signed_distance(model::means(g, surface_of(mesh, true)), mesh);
  const auto without = paper_signed_distance(model::means(g, surface_of(mesh, false)), mesh);
  EXPECT_EQ((with_bound <= 0).sum().item<std::int64_t>(), 0)
      << "min " << with_bound.min().item<double>();
  // The bound matters: a bare positive offset does penetrate under this metric.
  EXPECT_GT((without < 0).sum().item<std::int64_t>(), 100);
  g.offset_raw.uniform_(-10, -3);
  const auto random = paper_signed_distance(model::means(g, surface_of(mesh, true)), mesh);
  EXPECT_EQ((random <= 0).sum().item<std::int64_t>(), 0);
}

TEST(Anchored, SignedAndFreeParameterisationsKeepTheMeans) {
  const auto mesh = bumpy_sphere(2, 0.1);
  const auto s = surface_of(mesh, true);
  const auto g = random_gaussians(s, 200, 4);
  const auto mu = model::means(g, s);
  for (MeanParam p : {MeanParam::kSigned, MeanParam::kFree}) {
    const auto h = model::convert_mean_param(g, s, p);
    EXPECT_LT((model::means(h, s) - mu).abs().max().item<double>(), 1e-5) << model::to_string(p);
  }
  const auto signed_g = model::convert_mean_param(g, s, MeanParam::kSigned);
  EXPECT_LT((model::offsets(signed_g, s) - model::offsets(g, s)).abs().max().item<double>(), 1e-6);
  EXPECT_EQ(model::mean_param_from_string("free"), MeanParam::kFree);
  EXPECT_DAMA_ERROR(model::mean_param_from_string("xyz"), "--mean-param");
}

TEST(Anchored, GradientsMatchFiniteDifferences) {
  const auto mesh = bumpy_sphere(1, 0.2, at::kDouble);
  const auto s = surface_of(mesh, true);
  for (MeanParam p : {MeanParam::kPositive, MeanParam::kSigned, MeanParam::kFree}) {
    auto g = model::convert_mean_param(random_gaussians(s, 6, 5), s, p);
    std::vector<at::Tensor*> params = {&g.bary_logits, &g.offset_raw, &g.rot_rel};
    if (p == MeanParam::kFree) params = {&g.local_xyz, &g.rot_rel};
    for (auto* t : params) t->requires_grad_(true);
    torch::manual_seed(9);
    const auto wm = torch::randn({6, 3}, at::kDouble), wq = torch::randn({6, 4}, at::kDouble);
    auto loss = [&]() {
      const auto w = model::to_world(g, s);
      return (w.means * wm).sum() + (w.quats * wq).sum();
    };
    loss().backward();
    for (auto* t : params) {
      const auto analytic = t->grad().clone();
      auto numeric = torch::zeros_like(analytic);
      torch::NoGradGuard ng;
      for (std::int64_t i = 0; i < t->numel(); ++i) {
        const double h = 1e-6;
        auto flat = t->view({-1});
        const double x = flat[i].item<double>();
        flat[i] = x + h;
        const double up = loss().item<double>();
        flat[i] = x - h;
        const double down = loss().item<double>();
        flat[i] = x;
        numeric.view({-1})[i] = (up - down) / (2 * h);
      }
      EXPECT_LT((analytic - numeric).abs().max().item<double>(),
                1e-6 * (1 + numeric.abs().max().item<double>()))
          << model::to_string(p);
    }
  }
}

namespace {

// A surface with one folded face (its corners' normals lean under it), so that the tilted
// normals are exercised too.
AnchorSurface folded_surface(at::ScalarType dtype) {
  const auto mesh = bumpy_sphere(2, 0.15, dtype);
  auto s = surface_of(mesh, true);
  const auto corners = s.faces[0];
  const auto t = s.vertices[corners[1]] - s.vertices[corners[0]];
  const auto down = -0.3 * mesh.face_normals()[0] * t.norm();
  s.vertex_normals = s.vertex_normals.clone();
  for (int k = 0; k < 3; ++k) {
    const auto v = (k == 1 ? -t : t) + down;
    s.vertex_normals[corners[k]] = v / v.norm();
  }
  return s;
}

}  // namespace

// The fused kernels (model/fused_anchor.h) against the same maps in libtorch ops and autograd.
TEST(Anchored, FusedKernelsMatchTheLibtorchMapsAndTheirGradients) {
  for (auto dtype : {at::kFloat, at::kDouble}) {
    const auto s = folded_surface(dtype);
    for (MeanParam p : {MeanParam::kPositive, MeanParam::kSigned}) {
      SCOPED_TRACE(model::to_string(p) + (dtype == at::kFloat ? ", float32" : ", float64"));
      auto g = model::convert_mean_param(random_gaussians(s, 500, 6), s, p);
      g.face_id.slice(0, 0, 60).fill_(0);  // on the folded face
      g.offset_base = 0.01 * torch::rand({500}, s.vertices.options());
      g.rot_rel[7].zero_();  // a zero quaternion: clamped length
      ASSERT_TRUE(model::fusable(g, s));
      std::vector<at::Tensor*> params = {&g.bary_logits, &g.offset_raw, &g.rot_rel};
      for (auto* t : params) t->requires_grad_(true);
      const auto wm = torch::randn({500, 3}, s.vertices.options()),
                 wq = torch::randn({500, 4}, s.vertices.options()),
                 wp = torch::randn({500, 3}, s.vertices.options());
      auto run = [&](bool fused) {
        const auto w = fused ? model::to_world(g, s) : model::to_world_ops(g, s);
        const auto points = fused ? model::surface_points(g, s) : model::surface_points_ops(g, s);
        const auto loss = (w.means * wm).sum() + (w.quats * wq).sum() + (points * wp).sum();
        const auto grads = torch::autograd::grad({loss}, {g.bary_logits, g.offset_raw, g.rot_rel});
        return std::vector<at::Tensor>{w.means.detach(), w.quats.detach(), points.detach(),
                                       grads[0],         grads[1],         grads[2]};
      };
      const auto fused = run(true), ops = run(false);
      const double tol = dtype == at::kFloat ? 2e-5 : 1e-10;
      const char* names[] = {"means", "quats", "surface points", "d bary", "d offset", "d rot"};
      for (size_t i = 0; i < fused.size(); ++i) {
        const double scale = ops[i].abs().max().item<double>();
        EXPECT_GT(scale, 0) << names[i];
        EXPECT_LE((fused[i] - ops[i]).abs().max().item<double>(), tol * std::max(1.0, scale))
            << names[i];
      }
    }
  }
}

TEST(Anchored, SurfacesThatNeedGradientsTakeTheLibtorchMaps) {
  auto s = surface_of(bumpy_sphere(1, 0.1), true);
  const auto g = random_gaussians(s, 50, 2);
  EXPECT_TRUE(model::fusable(g, s));
  EXPECT_FALSE(model::fusable(model::convert_mean_param(g, s, MeanParam::kFree), s));
  s.vertices = s.vertices.clone().requires_grad_(true);
  EXPECT_FALSE(model::fusable(g, s));
  const auto w = model::to_world(g, s);
  w.means.sum().backward();
  EXPECT_GT(s.vertices.grad().abs().sum().item<double>(), 0);
  EXPECT_DAMA_ERROR(model::fused_anchor(g, s, true), "fused_anchor");
}

TEST(Anchored, OnACudaDeviceTheFusedMapIsTheCpuMap) {
  if (!render::cuda_kernels_built()) GTEST_SKIP() << "built without the CUDA kernels";
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device visible to libtorch";
  const at::Device gpu(at::kCUDA);
  const auto s = folded_surface(at::kFloat);
  const auto g = random_gaussians(s, 2000, 8);
  auto run = [&](at::Device device) {
    auto h = model::to_device(g, device);
    for (auto* t : {&h.bary_logits, &h.offset_raw, &h.rot_rel}) t->requires_grad_(true);
    const auto surface = model::to_device(s, device);
    EXPECT_TRUE(model::fusable(h, surface));
    const auto w = model::to_world(h, surface);
    const auto points = model::surface_points(h, surface);
    const auto wm = torch::linspace(-1, 1, 6000).view({2000, 3}).to(device);
    ((w.means * wm).sum() + w.quats.sum() + (points * wm).sum()).backward();
    return std::vector<at::Tensor>{w.means.cpu(),
                                   w.quats.cpu(),
                                   points.cpu(),
                                   h.bary_logits.grad().cpu(),
                                   h.offset_raw.grad().cpu(),
                                   h.rot_rel.grad().cpu()};
  };
  const auto cpu = run(at::kCPU), cuda = run(gpu);
  for (size_t i = 0; i < cpu.size(); ++i) {
    const double scale = std::max(1.0, cpu[i].abs().max().item<double>());
    EXPECT_LE((cuda[i] - cpu[i]).abs().max().item<double>(), 1e-5 * scale) << "output " << i;
  }
}
