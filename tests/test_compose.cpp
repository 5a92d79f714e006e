#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>

#include "dama/compose/transfer.h"
#include "dama/core/error.h"
#include "dama/render/rasterize.h"
#include "support/avatar_fixture.h"
#include "support/test_support.h"

using namespace dama;
using test::dressed_avatar;
using test::small_rig;
namespace fs = std::filesystem;

namespace {

compose::RefineOptions quick_refine() {
  compose::RefineOptions o;
  o.iterations = 15;
  o.views = 3;
  o.resolution = 40;
  return o;
}

model::AnchorSurface own_surface(const avatar::LayeredAvatar& a) {
  return model::pose_rig(small_rig(), a.body.params).surface;
}

// On every face both layers cover: min offset of `outer` − max offset of `inner` (F,) over
// those faces.
at::Tensor overlap_margins(const avatar::LayeredAvatar& a, const std::string& inner,
                           const std::string& outer) {
  const auto s = own_surface(a);
  const auto& gi = a.layers[a.find(inner)].gaussians;
  const auto& go = a.layers[a.find(outer)].gaussians;
  const std::int64_t nf = s.faces.size(0);
  auto top = torch::full({nf}, -1e9f), neg_bottom = torch::full({nf}, -1e9f);
  model::raise_face_maximum(top, gi.face_id, model::offsets(gi, s));
  model::raise_face_maximum(neg_bottom, go.face_id, -model::offsets(go, s));
  const auto both = (top > -1e8f) & (neg_bottom > -1e8f);
  return (-neg_bottom - top).masked_select(both);
}

}  // namespace

TEST(Compose, RestackWithReliefSetsUpperLayersOnTheLayerBelow) {
  auto a = dressed_avatar({"skin", "lower", "upper"});
  const auto s = own_surface(a);
  avatar::restack(a, s, 0, s.delta_min);
  // Each layer's base is the highest total offset below it less the face's δ_min (never below 0).
  auto top = torch::zeros({s.faces.size(0)});
  for (const auto& layer : a.layers) {
    const auto& g = layer.gaussians;
    const auto expected = (top - s.delta_min).clamp_min(0).index_select(0, g.face_id);
    EXPECT_LT((g.offset_base - expected).abs().max().item<float>(), 1e-7f) << layer.name;
    EXPECT_TRUE((model::offsets(g, s) > 0).all().item<bool>());
    model::raise_face_maximum(top, g.face_id, model::offsets(g, s));
  }
  // Still above the layers below wherever they overlap.
  EXPECT_GT(overlap_margins(a, "skin", "lower").min().item<float>(), 0.f);
  EXPECT_GT(overlap_margins(a, "lower", "upper").min().item<float>(), 0.f);
  EXPECT_GT(overlap_margins(a, "skin", "upper").min().item<float>(), 0.f);
}

TEST(Compose, TransferOntoAnIdenticalBodyReproducesTheSourceMeans) {
  auto source = dressed_avatar({"skin", "upper", "outer"});
  avatar::restack(source, own_surface(source), compose::kDefaultStackGap);
  auto target = source;
  compose::remove_layer(target, "upper");
  compose::TransferOptions o;
  o.layer = "upper";
  o.refine = false;
  const auto r = compose::transfer_layer(source, target, small_rig(), o);
  EXPECT_EQ(r.name, "upper");
  ASSERT_EQ(target.find("upper"), 1);  // default position: between skin and outer
  const auto s = own_surface(source);
  for (const char* name : {"upper", "outer"}) {
    const auto want = model::means(source.layers[source.find(name)].gaussians, s);
    const auto got = model::means(target.layers[target.find(name)].gaussians, s);
    EXPECT_LT((want - got).abs().max().item<double>(), 1e-7) << name;
  }
  EXPECT_EQ(r.report.check.body_exact.penetrating, 0);
  EXPECT_DOUBLE_EQ(r.report.check.worst_layer_offset_violation(), 0.0);

  // Refining it against itself barely moves it.
  auto refined_target = source;
  compose::remove_layer(refined_target, "upper");
  o.refine = true;
  o.refine_options = quick_refine();
  const auto rr = compose::transfer_layer(source, refined_target, small_rig(), o);
  ASSERT_EQ(rr.report.refined.size(), 1u);
  EXPECT_LT(rr.report.refined[0].second.mean_bary_shift_mm, 0.5);
}

TEST(Compose, TransferOntoAnotherShapeAndPoseFollowsTheTargetBody) {
  const auto source = dressed_avatar({"skin", "upper"});
  auto target = dressed_avatar({"skin"});
  target.body.params.betas = torch::tensor({1.0f, 0.5f, 0.f, 0.f});
  target.body.params.body_pose.view({21, 3})[17][1] = 1.0f;  // left elbow bent
  avatar::restack(target, own_surface(target));
  compose::TransferOptions o;
  o.layer = "upper";
  o.refine_options = quick_refine();
  const auto r = compose::transfer_layer(source, target, small_rig(), o);
  const auto s = own_surface(target);
  // Same faces and barycentric parameters, on the target's surface.
  const auto& g = target.layers[target.find("upper")].gaussians;
  EXPECT_TRUE(torch::equal(g.face_id, source.layers[1].gaussians.face_id));
  EXPECT_EQ(r.report.check.body_exact.penetrating, 0);
  EXPECT_EQ(r.report.check.body_paper.penetrating, 0);
  EXPECT_DOUBLE_EQ(r.report.check.worst_layer_offset_violation(), 0.0);
  EXPECT_GT(overlap_margins(target, "skin", "upper").min().item<float>(), 0.f);
}

TEST(Compose, OnACudaDeviceTheTransferIsRefinedAsOnTheCpu) {
  if (!render::cuda_kernels_built() || !torch::cuda::is_available())
    GTEST_SKIP() << "no CUDA device (this build's kernels or libtorch lack one)";
  const auto source = dressed_avatar({"skin", "upper"});
  auto transferred = [&](const std::string& device) {
    auto target = dressed_avatar({"skin"});
    target.body.params.betas = torch::tensor({1.0f, 0.5f, 0.f, 0.f});
    avatar::restack(target, own_surface(target));
    compose::TransferOptions o;
    o.layer = "upper";
    o.refine_options = quick_refine();
    o.refine_options.device = device;
    const auto r = compose::transfer_layer(source, target, small_rig(), o);
    return std::make_pair(target, r.report.refined.at(0).second);
  };
  const auto [cpu, cpu_report] = transferred("cpu");
  const auto [cuda, cuda_report] = transferred("cuda");
  const auto& g = cuda.layers[cuda.find("upper")].gaussians;
  EXPECT_TRUE(g.offset_raw.is_cpu());
  EXPECT_FALSE(g.offset_raw.requires_grad());
  EXPECT_NEAR(cuda_report.loss_before, cpu_report.loss_before, 1e-4 * cpu_report.loss_before);
  EXPECT_NEAR(cuda_report.loss_after, cpu_report.loss_after, 0.1 * cpu_report.loss_after);
  const auto s = own_surface(cuda);
  const double apart_mm =
      1000 * (model::means(g, s) - model::means(cpu.layers[cpu.find("upper")].gaussians, s))
                 .norm(2, 1)
                 .mean()
                 .item<double>();
  EXPECT_LE(apart_mm, 0.5);
}

TEST(Compose, ReorderingSwapsWhichLayerIsOutsideWhereverTheyOverlap) {
  auto a = dressed_avatar({"skin", "lower", "upper"});
  const auto before = overlap_margins(a, "lower", "upper");
  ASSERT_GT(before.numel(), 50);  // the waist
  EXPECT_GT(before.min().item<float>(), 0.f);
  compose::reorder_layers(a, {"upper", "lower"});
  EXPECT_EQ(a.layers[1].name, "upper");
  EXPECT_EQ(a.layers[2].name, "lower");
  const auto r = compose::restack_and_refine(a, small_rig(), {}, {}, compose::kDefaultStackGap);
  const auto after = overlap_margins(a, "upper", "lower");
  EXPECT_EQ(after.numel(), before.numel());
  EXPECT_GT(after.min().item<float>(), 0.f);
  EXPECT_DOUBLE_EQ(r.check.worst_layer_offset_violation(), 0.0);
  EXPECT_EQ(r.check.body_exact.penetrating, 0);
}

TEST(Compose, StackingASecondGarmentOfOneKindGoesOnTop) {
  const auto source = dressed_avatar({"skin", "upper"});
  auto target = dressed_avatar({"skin", "upper", "outer"});
  compose::TransferOptions o;
  o.layer = "upper";
  o.refine = false;
  const auto r = compose::transfer_layer(source, target, small_rig(), o);
  EXPECT_EQ(r.name, "upper_2");
  EXPECT_EQ(target.find("upper_2"), 2);  // above the first upper, below the outer garment
  const float gap = static_cast<float>(compose::kDefaultStackGap);
  EXPECT_GE(overlap_margins(target, "upper", "upper_2").min().item<float>(), gap - 1e-6f);
  EXPECT_GE(overlap_margins(target, "upper_2", "outer").min().item<float>(), gap - 1e-6f);
  EXPECT_DOUBLE_EQ(r.report.check.worst_layer_offset_violation(), 0.0);
}

TEST(Compose, BadRequestsAreRefusedWithTheReason) {
  auto a = dressed_avatar({"skin", "upper"});
  auto other = a;
  other.body.builtin_faces = 8000;
  compose::TransferOptions o;
  o.layer = "upper";
  EXPECT_DAMA_ERROR(compose::transfer_layer(other, a, small_rig(), o), "different face counts");
  o.layer = "hat";
  EXPECT_DAMA_ERROR(compose::transfer_layer(a, a, small_rig(), o), "no layer 'hat'");
  EXPECT_DAMA_ERROR(compose::reorder_layers(a, {"upper", "upper"}), "named twice");
  EXPECT_DAMA_ERROR(compose::reorder_layers(a, {"jeans"}), "skin,upper");
  EXPECT_DAMA_ERROR(compose::remove_layer(a, "jeans"), "no layer 'jeans'");
  EXPECT_EQ(compose::split_names("skin, upper,,lower"),
            (std::vector<std::string>{"skin", "upper", "lower"}));
}

TEST(Compose, WritingAnAvatarNeverLeavesAHalfWrittenDirectory) {
  test::TempDir dir;
  const auto a = dressed_avatar({"skin", "upper"});
  const fs::path out = dir / "composed";
  compose::write_composed_avatar(out, a, small_rig(), {{"operation", "test"}}, false);
  for (const char* f : {"avatar.json", "layers/upper.npz", "body.npz", "compose.json",
                        "export/posed/full.ply", "export/canonical/upper.ply"}) {
    EXPECT_TRUE(fs::exists(out / f)) << f;
  }
  EXPECT_DAMA_ERROR(compose::write_composed_avatar(out, a, small_rig(), {}, false), "--overwrite");
  auto b = a;
  compose::remove_layer(b, "upper");
  compose::write_composed_avatar(out, b, small_rig(), {}, true);
  EXPECT_FALSE(fs::exists(out / "layers/upper.npz"));
  EXPECT_EQ(avatar::load_avatar(out).layers.size(), 1u);
  // Nothing else beside it: no temporary or previous folder left behind.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
}

TEST(Compose, RefiningTheOnlyLayerAgainstItselfLeavesItInPlace) {
  auto a = dressed_avatar({"upper"});
  const auto s = own_surface(a);
  const auto before = model::means(a.layers[0].gaussians, s);
  const auto reference = a.layers[0].gaussians;
  const auto r = compose::refine_layer(a, 0, reference, s, quick_refine());
  EXPECT_EQ(r.iterations, 15);
  EXPECT_LT(r.loss_before, 1e-6);
  EXPECT_LT((model::means(a.layers[0].gaussians, s) - before).norm(2, 1).max().item<double>(),
            1e-4);
  compose::RefineOptions bad = quick_refine();
  bad.views = 0;
  EXPECT_DAMA_ERROR(compose::refine_layer(a, 0, reference, s, bad), "views ≥ 1");
}
