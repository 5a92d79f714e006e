// The built-in procedural body: topology, triangle quality, skeleton, skinning, shape
// parameters and deformation under bends.
#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>

#include "dama/body/body_checks.h"
#include "dama/body/builtin.h"
#include "dama/body/builtin_cache.h"
#include "dama/body/skeleton.h"
#include "dama/geometry/mesh_checks.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/subdivision.h"
#include "dama/geometry/trimesh.h"
#include "support/test_support.h"

using namespace dama::body;
namespace geo = dama::geometry;

namespace {

constexpr double kPi = 3.14159265358979323846;

const BodyModel& body() {
  static const BodyModel model = [] {
    const auto t0 = std::chrono::steady_clock::now();
    BodyModel m = make_builtin_body();
    std::printf("[ timing ] built-in body generated in %.2f s\n",
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    return m;
  }();
  return model;
}

BodyParams with_joint(int64_t joint, std::array<float, 3> aa) {
  BodyParams p;
  at::Tensor full = at::zeros({55, 3});
  full[joint] = at::tensor({aa[0], aa[1], aa[2]});
  return from_pose165(full.reshape({-1}), at::zeros({3}), at::zeros({4}));
}

}  // namespace

TEST(BuiltinBody, TemplateIsWatertightWithGoodTriangles) {
  const BodyModel& b = body();
  const int64_t F = b.num_faces();
  EXPECT_GE(F, 20000);
  EXPECT_LE(F, 40000);
  const geo::TopologyReport topo = geo::check_topology(b.template_vertices(), b.faces());
  EXPECT_TRUE(topo.watertight()) << topo.summary();
  EXPECT_EQ(topo.genus(), 0);
  EXPECT_EQ(topo.components, 1);
  EXPECT_EQ(topo.unreferenced_vertices, 0);
  const geo::TriangleQuality q = geo::triangle_quality(b.template_vertices(), b.faces());
  std::printf("[ figures ] %lld vertices, %lld faces; %s\n",
              static_cast<long long>(b.num_vertices()), static_cast<long long>(F),
              q.summary().c_str());
  EXPECT_GE(q.fraction_min_angle_ge_15, 0.99);
  EXPECT_EQ(geo::find_self_intersections(b.template_vertices(), b.faces()).count, 0);
  // Closed and outward: positive volume close to an adult's (~0.06–0.08 m³).
  const double volume = geo::mesh_volume(b.template_vertices(), b.faces());
  std::printf("[ figures ] volume %.4f m^3, surface %.3f m^2\n", volume,
              b.canonical_mesh().surface_area());
  EXPECT_GT(volume, 0.045);
  EXPECT_LT(volume, 0.095);
}

TEST(BuiltinBody, SkeletonIsSmplxsAndSitsInsideTheBody) {
  const BodyModel& b = body();
  EXPECT_EQ(b.joint_names(), joint_names());
  EXPECT_EQ(b.parents(), joint_parents());
  const at::Tensor J = b.data().joint_template;
  const geo::MeshDistance sdf(b.template_vertices(), b.faces());
  const at::Tensor d = sdf.signed_distance(J);
  for (int64_t j = 0; j < kNumJoints; ++j) {
    EXPECT_LT(d[j].item<float>(), 0.0f) << joint_names()[j] << " lies outside the body";
  }
  // SMPL-X canonical space: y up, facing +z, the body's left on +x, arms out, pelvis near the
  // origin's height band, feet at about −1.27.
  const at::Tensor v = b.template_vertices();
  const double top = v.select(1, 1).max().item<double>(),
               bottom = v.select(1, 1).min().item<double>();
  std::printf("[ figures ] stature %.3f m (y from %.3f to %.3f), arm span %.3f m\n", top - bottom,
              bottom, top, (v.select(1, 0).max() - v.select(1, 0).min()).item<double>());
  EXPECT_GT(top - bottom, 1.60);
  EXPECT_LT(top - bottom, 1.85);
  EXPECT_NEAR(bottom, -1.27, 0.02);
  EXPECT_NEAR(builtin_neutral_stature(), top - bottom, 1e-6);
  // Zero parameters give the template (pose correctives vanish at zero pose).
  EXPECT_TRUE(at::allclose(b.pose(BodyParams()).vertices, v, 1e-6, 1e-6));
  EXPECT_GT(J[kLeftWrist][0].item<float>(), 0.6f);
  EXPECT_LT(J[kRightWrist][0].item<float>(), -0.6f);
  // The nose is the front-most point of the head.
  const at::Tensor head = v.index_select(0, at::nonzero(v.select(1, 1) > 0.25).view({-1}));
  const int64_t front = head.select(1, 2).argmax().item<int64_t>();
  EXPECT_NEAR(head[front][0].item<float>(), 0.0f, 0.02f);
  EXPECT_GT(head[front][2].item<float>(), 0.1f);
}

TEST(BuiltinBody, SkinningWeightsAreSparseNormalisedAndSmooth) {
  const BodyModel& b = body();
  const at::Tensor W = b.skinning_weights();
  EXPECT_LE((W > 0).sum(1).max().item<int64_t>(), 4);
  EXPECT_TRUE(at::allclose(W.sum(1), at::ones({b.num_vertices()}), 1e-5, 1e-5));
  EXPECT_GE(W.min().item<float>(), 0.0f);
  // Smooth: neighbours differ little (total variation across each edge). The fingers of the
  // mitten have phalanges of 2–4 cm over 5 mm edges, so their transitions are steeper.
  const geo::EdgeTopology edges = geo::edge_topology(b.faces());
  const at::Tensor a = edges.edges.select(1, 0), c = edges.edges.select(1, 1);
  const at::Tensor jump = 0.5 * (W.index_select(0, a) - W.index_select(0, c)).abs().sum(1);
  const at::Tensor in_hand =
      (W.narrow(1, kLeftWrist, 2).sum(1) + W.narrow(1, kLeftHandFirst, 30).sum(1)) > 0.5;
  const at::Tensor hand_edge = in_hand.index_select(0, a) | in_hand.index_select(0, c);
  const float body_max = at::where(hand_edge, at::zeros_like(jump), jump).max().item<float>();
  const float hand_max = at::where(hand_edge, jump, at::zeros_like(jump)).max().item<float>();
  std::printf(
      "[ figures ] skinning weights: largest change across an edge %.3f (hands %.3f), "
      "mean %.4f\n",
      body_max, hand_max, jump.mean().item<float>());
  EXPECT_LT(body_max, 0.25f);
  EXPECT_LT(hand_max, 0.45f);
  // The 22 body joints, the jaw and every finger joint drive some vertices; eyes none.
  const at::Tensor used = W.amax(0);
  for (int64_t j = 0; j < kNumJoints; ++j) {
    if (j == kLeftEye || j == kRightEye) {
      EXPECT_EQ(used[j].item<float>(), 0.0f);
    } else {
      // Phalanges of the fused mitten share their vertices with the neighbouring fingers.
      EXPECT_GT(used[j].item<float>(), j >= kLeftHandFirst ? 0.3f : 0.5f) << joint_names()[j];
    }
  }
}

TEST(BuiltinBody, ElbowAndKneeBendsKeepVolumeAndOrientation) {
  const BodyModel& b = body();
  // 90° flexion: forearms swing forward (+z), shanks backward (−z).
  const struct {
    int64_t joint;
    std::array<double, 3> axis;
  } bends[] = {{kLeftElbow, {0, -1, 0}},
               {kRightElbow, {0, 1, 0}},
               {kLeftKnee, {1, 0, 0}},
               {kRightKnee, {1, 0, 0}}};
  for (const auto& bend : bends) {
    const at::Tensor aa =
        at::tensor({bend.axis[0], bend.axis[1], bend.axis[2]}, at::kDouble) * (kPi / 2);
    const BendCheck c = check_bend(b, bend.joint, aa);
    std::printf(
        "[ figures ] %s 90 deg: local volume ratio %.4f over %lld faces, %lld flipped "
        "faces, %lld self-intersecting pairs\n",
        c.joint.c_str(), c.local_volume_ratio, static_cast<long long>(c.faces_in_region),
        static_cast<long long>(c.flipped_faces), static_cast<long long>(c.self_intersections));
    EXPECT_NEAR(c.local_volume_ratio, 1.0, 0.10) << c.joint;
    EXPECT_EQ(c.flipped_faces, 0) << c.joint;
    EXPECT_GT(c.faces_in_region, 100);
  }
  // The bend really bends: the left wrist moves to the front.
  const PosedBody bent = b.pose(with_joint(kLeftElbow, {0, -static_cast<float>(kPi / 2), 0}));
  EXPECT_GT(bent.joints[kLeftWrist][2].item<float>(), 0.2f);
}

TEST(BuiltinBody, ShapeParametersMoveOneTemplate) {
  const BodyModel& b = body();
  auto shaped = [&](std::array<float, 4> beta) {
    BodyParams p;
    p.betas = at::tensor({beta[0], beta[1], beta[2], beta[3]});
    return p;
  };
  const at::Tensor rest = b.shaped_vertices(BodyParams());
  // Stature: +1 → +10 cm, feet stay on the floor.
  const at::Tensor tall = b.shaped_vertices(shaped({1, 0, 0, 0}));
  EXPECT_NEAR((tall.select(1, 1).max() - rest.select(1, 1).max()).item<float>(), 0.10, 2e-3);
  EXPECT_NEAR((tall.select(1, 1).min() - rest.select(1, 1).min()).item<float>(), 0.0, 1e-3);
  // Girth: +1 → thicker, more volume; the skeleton stays.
  const double v0 = geo::mesh_volume(rest, b.faces());
  const double v1 = geo::mesh_volume(b.shaped_vertices(shaped({0, 1, 0, 0})), b.faces());
  EXPECT_GT(v1 / v0, 1.12);
  EXPECT_LT(v1 / v0, 1.30);
  EXPECT_TRUE(at::allclose(b.rest_joints(shaped({0, 1, 0, 0})), b.rest_joints(BodyParams())));
  // Shoulder and hip width: +1 → joints 5 cm further apart.
  auto spread = [&](const BodyParams& p, int64_t l, int64_t r) {
    const at::Tensor J = b.rest_joints(p);
    return (J[l][0] - J[r][0]).item<float>();
  };
  EXPECT_NEAR(spread(shaped({0, 0, 1, 0}), kLeftShoulder, kRightShoulder) -
                  spread(BodyParams(), kLeftShoulder, kRightShoulder),
              0.05, 1e-4);
  EXPECT_NEAR(
      spread(shaped({0, 0, 0, 1}), kLeftHip, kRightHip) - spread(BodyParams(), kLeftHip, kRightHip),
      0.05, 1e-4);
  EXPECT_NEAR(builtin_betas(builtin_neutral_stature() + 0.05, 1.1, 0.0, -0.05)[0].item<float>(),
              0.5, 1e-4);
  // Different shapes stay free of self-intersections and keep the joints inside.
  for (const auto& beta : {std::array<float, 4>{1, 1, 1, 1}, std::array<float, 4>{-1, -1, -1, -1},
                           std::array<float, 4>{0.5f, -1, 1, -1}}) {
    const at::Tensor v = b.shaped_vertices(shaped(beta));
    EXPECT_EQ(geo::find_self_intersections(v, b.faces(), 0).count, 0);
    const geo::MeshDistance sdf(v, b.faces());
    EXPECT_LT(sdf.signed_distance(b.rest_joints(shaped(beta)).narrow(0, 0, 22)).max().item<float>(),
              0.0f);
  }
}

TEST(BuiltinBody, FingersJawAndEyesAcceptParameters) {
  const BodyModel& b = body();
  const at::Tensor rest = b.pose(BodyParams()).vertices;
  auto moved = [&](int64_t joint, std::array<float, 3> aa) {
    return (b.pose(with_joint(joint, aa)).vertices - rest).norm(2, -1).max().item<float>();
  };
  EXPECT_GT(moved(finger_joint(true, kIndex, 0), {0, 0, -1.0f}), 0.02f);
  EXPECT_GT(moved(finger_joint(false, kThumb, 1), {0, 0.8f, 0}), 0.01f);
  EXPECT_GT(moved(kJaw, {0.3f, 0, 0}), 0.01f);
  EXPECT_EQ(moved(kLeftEye, {0.3f, 0, 0}), 0.0f);
}

TEST(BuiltinBody, SubdividedBodyPosesConsistently) {
  const BodyModel& b = body();
  const BodyModel sub = b.subdivided(1);
  EXPECT_EQ(sub.num_faces(), 4 * b.num_faces());
  EXPECT_TRUE(at::equal(sub.data().face_parent, at::arange(b.num_faces()).repeat_interleave(4)));
  BodyParams p;
  at::manual_seed(2);
  p.body_pose = at::randn({63}) * 0.4;
  p.betas = at::tensor({0.5f, -0.5f, 0.3f, 0.2f});
  p.transl = at::tensor({0.1f, 0.2f, 0.3f});
  const PosedBody a = b.pose(p), s = sub.pose(p);
  const int64_t V = b.num_vertices();
  EXPECT_TRUE(at::allclose(s.vertices.narrow(0, 0, V), a.vertices, 1e-5, 1e-5));
  // New vertices: exactly the midpoint minus ¼ (T_a − T_b)(p_a − p_b) (see test_body_smplx).
  const geo::Subdivision map = geo::subdivide_midpoint(b.template_vertices(), b.faces());
  const at::Tensor ia = map.vertex_parents.select(1, 0).narrow(0, V, map.vertices.size(0) - V);
  const at::Tensor ib = map.vertex_parents.select(1, 1).narrow(0, V, map.vertices.size(0) - V);
  const at::Tensor T = at::matmul(b.skinning_weights().to(at::kDouble),
                                  a.skinning_transforms.reshape({55, 16}).to(at::kDouble))
                           .reshape({V, 4, 4})
                           .narrow(1, 0, 3)
                           .narrow(2, 0, 3);
  // Correctives are carried like blend shapes (midpoints average), so p_m is the midpoint too.
  EXPECT_TRUE(at::allclose(sub.corrected_rest_vertices(p),
                           map.interpolate(b.corrected_rest_vertices(p)), 1e-5, 1e-6));
  const at::Tensor rest = b.corrected_rest_vertices(p).to(at::kDouble);
  const at::Tensor dR = T.index_select(0, ia) - T.index_select(0, ib);
  const at::Tensor dp = rest.index_select(0, ia) - rest.index_select(0, ib);
  const at::Tensor va = a.vertices.to(at::kDouble);
  const at::Tensor predicted = 0.5 * (va.index_select(0, ia) + va.index_select(0, ib)) -
                               0.25 * at::matmul(dR, dp.unsqueeze(-1)).squeeze(-1);
  EXPECT_TRUE(
      at::allclose(s.vertices.narrow(0, V, ia.size(0)).to(at::kDouble), predicted, 2e-5, 2e-5));
  // And the correction is small: a subdivided posed body is within a few mm of the posed
  // mesh's midpoints.
  const at::Tensor mid = 0.5 * (va.index_select(0, ia) + va.index_select(0, ib));
  EXPECT_LT(
      (s.vertices.narrow(0, V, ia.size(0)).to(at::kDouble) - mid).norm(2, -1).max().item<double>(),
      3e-3);
}

TEST(BuiltinBody, GenerationIsDeterministicAndSized) {
  // A fresh generation reproduces the cached template bit for bit.
  BuiltinOptions fresh;
  fresh.use_cache = false;
  const BodyModel again = make_builtin_body(fresh);
  EXPECT_TRUE(at::equal(again.template_vertices(), body().template_vertices()));
  EXPECT_TRUE(at::equal(again.faces(), body().faces()));
  EXPECT_TRUE(at::equal(again.skinning_weights(), body().skinning_weights()));
  EXPECT_NEAR(static_cast<double>(body().num_faces()), 30000.0, 0.15 * 30000);
  // The face count is adjustable; the skeleton stays.
  BuiltinOptions coarse;
  coarse.target_faces = 8000;
  const BodyModel small = make_builtin_body(coarse);
  EXPECT_NEAR(static_cast<double>(small.num_faces()), 8000.0, 0.15 * 8000);
  EXPECT_TRUE(geo::check_topology(small.template_vertices(), small.faces()).watertight());
  EXPECT_TRUE(at::equal(small.data().joint_template, body().data().joint_template));
}

TEST(BuiltinBody, DiskCacheRoundTripsAndRejectsMismatches) {
  dama::test::TempDir dir;
  const auto path = dir / "entry.npz";
  builtin_cache::store(path, 42, body().data());
  LbsData back;
  ASSERT_TRUE(builtin_cache::load(path, 42, back));
  EXPECT_TRUE(at::equal(back.v_template, body().template_vertices()));
  EXPECT_TRUE(at::equal(back.faces, body().faces()));
  EXPECT_TRUE(at::equal(back.weights, body().skinning_weights()));
  EXPECT_TRUE(at::equal(back.posedirs.to_dense(), body().data().posedirs.to_dense()));
  const BodyModel reloaded(back);
  BodyParams p;
  p.body_pose = at::randn({63}) * 0.3;
  EXPECT_TRUE(at::allclose(reloaded.pose(p).vertices, body().pose(p).vertices, 1e-6, 1e-6));
  LbsData other;
  EXPECT_FALSE(builtin_cache::load(path, 43, other));  // another fingerprint
  dama::test::write_bytes(dir / "broken.npz", "not a zip");
  EXPECT_FALSE(builtin_cache::load(dir / "broken.npz", 42, other));
  EXPECT_FALSE(builtin_cache::load(dir / "absent.npz", 42, other));
}

// Its sparse pose correctives and the incidence-matrix normals, against the same body with dense
// correctives and normals accumulated face by face: positions, normals and the gradients of pose,
// shape and translation (float64); and its sparse skinning against the dense weights.
TEST(BuiltinBody, SparseCorrectivesAndNormalsMatchDenseReferences) {
  const BodyModel& sparse = body();
  ASSERT_TRUE(sparse.data().posedirs.is_sparse());
  LbsData data = sparse.data();
  data.posedirs = data.posedirs.to_dense();
  const BodyModel dense(data);
  at::manual_seed(5);
  const int64_t S = sparse.num_betas() + sparse.num_expression();
  const at::Tensor probe = at::randn({2, sparse.num_vertices(), 3}, at::kDouble);
  std::vector<at::Tensor> grads[2];
  PosedBody posed[2];
  for (int m = 0; m < 2; ++m) {
    at::manual_seed(6);
    const at::Tensor pose = (at::randn({2, 55, 3}, at::kDouble) * 0.3).requires_grad_(true);
    const at::Tensor shape = at::randn({2, S}, at::kDouble).requires_grad_(true);
    const at::Tensor transl = at::randn({2, 3}, at::kDouble).requires_grad_(true);
    posed[m] = (m == 0 ? sparse : dense).forward(pose, shape, transl);
    ((posed[m].vertices + posed[m].normals) * probe).sum().backward();
    grads[m] = {pose.grad(), shape.grad(), transl.grad()};
  }
  EXPECT_TRUE(at::allclose(posed[0].vertices, posed[1].vertices, 1e-10, 1e-10));
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(at::allclose(grads[0][k], grads[1][k], 1e-8, 1e-8)) << k;
  // Normals: Σ of the unnormalised face normals around each vertex, one face at a time.
  const at::Tensor v = posed[0].vertices.detach(), f = sparse.faces();
  const at::Tensor a = v.index_select(1, f.select(1, 0)), b = v.index_select(1, f.select(1, 1)),
                   c = v.index_select(1, f.select(1, 2));
  const at::Tensor n = at::cross(b - a, c - a, -1);
  at::Tensor sum = at::zeros_like(v);
  for (int k = 0; k < 3; ++k) sum.index_add_(1, f.select(1, k), n);
  EXPECT_TRUE(at::allclose(posed[0].normals, sum / sum.norm(2, -1, true), 1e-10, 1e-10));
  // Skinning (sparse weights here) against Σ_j W_vj A_j [v_posed; 1] with the dense weights.
  ASSERT_LT(sparse.skinning_weights().ne(0).sum().item<int64_t>(),
            sparse.skinning_weights().numel() / 2);
  const BodyParams p = with_joint(joint_index("left_elbow"), {0.2f, -0.9f, 0.3f});
  const PosedBody one = sparse.pose(p);
  const at::Tensor T =
      at::einsum("vj,jrc->vrc", {sparse.skinning_weights(), one.skinning_transforms});
  const at::Tensor rest = sparse.corrected_rest_vertices(p);
  const at::Tensor skinned =
      at::matmul(T.narrow(1, 0, 3).narrow(2, 0, 3), rest.unsqueeze(-1)).squeeze(-1) +
      T.narrow(1, 0, 3).select(2, 3);
  EXPECT_LT((one.vertices - skinned).abs().max().item<double>(), 1e-5);
}
