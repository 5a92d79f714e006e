// The body-fit refinement on a synthetic subject with a known answer: the masks are rendered
// from the true body, the fit handed to it is the truth with one arm swung by 10° and the whole
// body moved by 3 cm; a hand hidden in a garment stays where the fit put it; and the garment term
// is lowest with a leg in the middle of its trousers.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <map>

#include "dama/avatar/layered_avatar.h"
#include "dama/body/body_params.h"
#include "dama/body/skeleton.h"
#include "dama/core/labels.h"
#include "dama/eval/body_error.h"
#include "dama/geometry/rotation.h"
#include "dama/io/dataset.h"
#include "dama/recon/body_refinement.h"
#include "dama/recon/reconstruct.h"
#include "dama/synth/synthesize.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace dama;

namespace {

constexpr double kDeg = M_PI / 180.0;

// Subject 0 (t-shirt: bare forearms) at 256², 8 training views, the exact fit.
struct Subject {
  test::TempDir dir{"dama_body_fit"};
  io::Dataset dataset;
  recon::TrainingData data;
  std::unique_ptr<model::BodyRig> rig;
  body::BodyParams truth;
  Subject() {
    synth::SynthOptions o;
    o.subject = 0;
    o.resolution = 256;
    o.supersample = 1;
    o.rig.train_views = 8;
    o.rig.test_views = 1;
    o.samples = 1000;
    o.body_faces = 12000;
    o.fit_noise = {0, 0, 0};
    synth::synthesize(o, dir.path());
    dataset = io::read_dataset(dir.path());
    data = recon::load_training_data(dataset, 0);
    avatar::BodyReference ref;
    ref.builtin_faces = 12000;
    rig = std::make_unique<model::BodyRig>(avatar::make_rig(ref, "test"));
    truth = body::read_body_params_npz(dir / "gt/body.npz");
  }
};

Subject& subject() {
  static Subject s;
  return s;
}

// The fit rotated at joint `joint` (1..21) by `angle` about `axis` (3), applied after its pose.
body::BodyParams rotated_joint(const body::BodyParams& p, std::int64_t joint, at::Tensor axis,
                               double angle) {
  body::BodyParams out = p;
  out.body_pose = p.body_pose.clone();
  auto aa = out.body_pose.narrow(0, 3 * (joint - 1), 3);
  const auto r = at::matmul(geometry::axis_angle_to_matrix(axis / axis.norm() * angle),
                            geometry::axis_angle_to_matrix(aa.clone()));
  aa.copy_(geometry::matrix_to_axis_angle(r));
  return out;
}

double angle_between_deg(const at::Tensor& a, const at::Tensor& b) {
  const double c = (at::dot(a, b) / (a.norm() * b.norm())).item<double>();
  return std::acos(std::min(1.0, std::max(-1.0, c))) / kDeg;
}

// No fitting step, and every data term but `kept` off (the prior is zero at the given fit): the
// objective at the given fit is that term alone.
recon::Stage1Config only_term(double recon::Stage1Config::*kept) {
  const recon::Stage1Config defaults;
  recon::Stage1Config cfg;
  cfg.body_iterations = 0;
  for (auto term :
       {&recon::Stage1Config::body_lambda_silhouette, &recon::Stage1Config::body_lambda_skin,
        &recon::Stage1Config::body_lambda_garment, &recon::Stage1Config::body_lambda_contour})
    cfg.*term = 0;
  cfg.*kept = defaults.*kept;
  return cfg;
}

}  // namespace

TEST(DistanceToForeground, MatchesBruteForce) {
  const auto fg = at::rand({23, 31}) > 0.93;
  const auto d = recon::distance_to_foreground(fg);
  const auto pts = fg.nonzero().to(at::kFloat);  // (P,2) rows, cols
  ASSERT_GT(pts.size(0), 0);
  for (int i = 0; i < 23; ++i) {
    for (int j = 0; j < 31; ++j) {
      const auto q = at::tensor({float(i), float(j)}).view({1, 2});
      const double expected = (pts - q).norm(2, 1).min().item<double>();
      EXPECT_NEAR(d[i][j].item<double>(), expected, 1e-4) << i << "," << j;
    }
  }
  EXPECT_TRUE(
      std::isinf(recon::distance_to_foreground(at::zeros({4, 5}, at::kBool))[2][3].item<float>()));
}

// The field between and beyond its cell centres against a plain bilinear loop (with the L1
// distance to the border added outside), in a non-square field with a scale and shift, and its
// gradient against finite differences.
TEST(DistanceField, IsBilinearInsideAndGrowsWithTheDistanceBeyondTheBorder) {
  at::manual_seed(8);
  const int64_t h = 7, w = 11;
  const at::Tensor values = at::rand({h, w}) * 5;
  const double scale = 2, shift = 0.5;
  const recon::DistanceField field(values, scale, shift);
  auto reference = [&](double x, double y) {
    double cx = x * scale + shift, cy = y * scale + shift;
    const double beyond =
        std::abs(cx - std::clamp(cx, 0.0, w - 1.0)) + std::abs(cy - std::clamp(cy, 0.0, h - 1.0));
    cx = std::clamp(cx, 0.0, w - 1.0);
    cy = std::clamp(cy, 0.0, h - 1.0);
    const auto x0 = std::min<int64_t>(static_cast<int64_t>(cx), w - 2);
    const auto y0 = std::min<int64_t>(static_cast<int64_t>(cy), h - 2);
    const double fx = cx - x0, fy = cy - y0;
    auto v = [&](int64_t yy, int64_t xx) { return values[yy][xx].item<double>(); };
    return (1 - fy) * ((1 - fx) * v(y0, x0) + fx * v(y0, x0 + 1)) +
           fy * ((1 - fx) * v(y0 + 1, x0) + fx * v(y0 + 1, x0 + 1)) + beyond;
  };
  // Points inside, near the last centres, and beyond each side (none on a kink: at the border
  // itself the gradient is one-sided).
  const at::Tensor xy =
      at::cat(
          {at::rand({40, 2}) * at::tensor({5.0f, 3.0f}),
           at::tensor({4.7f, 2.7f, -1.3f, 1.1f, 7.2f, 2.0f, 1.0f, -2.5f, 2.0f, 4.4f, -3.0f, 9.0f})
               .view({-1, 2})})
          .requires_grad_(true);
  const at::Tensor d = field.sample(xy);
  for (int64_t i = 0; i < xy.size(0); ++i) {
    EXPECT_NEAR(d[i].item<double>(), reference(xy[i][0].item<double>(), xy[i][1].item<double>()),
                1e-4)
        << i;
  }
  d.sum().backward();
  const double eps = 1e-3;
  for (int64_t i = 0; i < xy.size(0); ++i) {
    for (int c = 0; c < 2; ++c) {
      double at_plus[2] = {xy[i][0].item<double>(), xy[i][1].item<double>()};
      double at_minus[2] = {at_plus[0], at_plus[1]};
      at_plus[c] += eps;
      at_minus[c] -= eps;
      const double numeric =
          (reference(at_plus[0], at_plus[1]) - reference(at_minus[0], at_minus[1])) / (2 * eps);
      EXPECT_NEAR(xy.grad()[i][c].item<double>(), numeric, 2e-3) << i << " " << c;
    }
  }
  EXPECT_THROW(recon::DistanceField(at::zeros({1, 5})), Error);
}

// An elbow bent further moves one of the 22 measured joints, its wrist: the mean is that joint's
// distance over 22, and the wrist is named as the worst.
// The coverage of a disc (area fractions, as an anti-aliased alpha matte holds them): the outline
// found on a 4× finer grid lies within a quarter of a pixel of the true circle, inside and out;
// the pixels alone (coverage ≥ 0.5) place it about a pixel off at worst.
TEST(SignedDistanceToOutline, FindsADiscsEdgeToASubPixel) {
  const int n = 64, ss = 16;
  const double cx = 31.7, cy = 30.2, radius = 10.3;  // index coordinates, pixel centres at integers
  const auto fine = (at::arange(n * ss, at::kDouble) + 0.5) / ss - 0.5;
  const auto grid = at::meshgrid({fine, fine}, "ij");
  const auto inside =
      ((grid[1] - cx).pow(2) + (grid[0] - cy).pow(2) <= radius * radius).to(at::kFloat);
  const auto coverage = at::avg_pool2d(inside.view({1, 1, n * ss, n * ss}), {ss, ss}).squeeze();
  // Largest error over points at known distances from the circle (nearest fine cell).
  auto largest_error = [&](int scale) {
    const auto d = recon::signed_distance_to_outline(coverage.contiguous(), scale);
    EXPECT_EQ(d.size(0), n * scale);
    double worst = 0;
    for (double delta : {-2.0, -1.0, -0.3, 0.0, 0.3, 1.0, 2.0}) {
      for (int k = 0; k < 24; ++k) {
        const double a = 2 * M_PI * k / 24.0;
        const double x = cx + (radius + delta) * std::cos(a);
        const double y = cy + (radius + delta) * std::sin(a);
        const auto i = static_cast<std::int64_t>(std::lround((y + 0.5) * scale - 0.5));
        const auto j = static_cast<std::int64_t>(std::lround((x + 0.5) * scale - 0.5));
        worst = std::max(worst, std::abs(d[i][j].item<double>() / scale - delta));
      }
    }
    return worst;
  };
  const double fine_error = largest_error(4), pixel_error = largest_error(1);
  std::cout << "largest error of the outline's distance: " << fine_error << " px on a 4x grid, "
            << pixel_error << " px on the pixels\n";
  EXPECT_LT(fine_error, 0.25);
  EXPECT_GT(pixel_error, 2 * fine_error);
}

TEST(BodyError, NamesTheWorstJointAndAveragesOverThePelvisAndTwentyOneJoints) {
  Subject& s = subject();
  const auto& model = s.rig->coarse;
  const auto bent =
      rotated_joint(s.truth, body::kLeftElbow, at::tensor({0.f, 1.f, 0.f}), 20 * kDeg);
  const double wrist_mm = 1000 * (model.pose(bent).joints[body::kLeftWrist] -
                                  model.pose(s.truth).joints[body::kLeftWrist])
                                     .norm()
                                     .item<double>();
  ASSERT_GT(wrist_mm, 50);  // a forearm of ~25 cm through 20°
  const eval::BodyError e = eval::body_error(model, bent, s.truth);
  EXPECT_EQ(e.worst_joint, "left_wrist");
  EXPECT_NEAR(e.worst_joint_mm, wrist_mm, 1e-3);
  EXPECT_NEAR(e.joint_mm, wrist_mm / 22, 1e-3);
  EXPECT_GT(e.vertex_mm, 0);
  EXPECT_NEAR(eval::body_error(model, s.truth, s.truth).joint_mm, 0, 1e-9);
}

namespace {

// The subject's fit with the left arm swung 10° and the pelvis shifted 3 cm.
body::BodyParams swung_arm_and_shifted(const Subject& s) {
  body::BodyParams given =
      rotated_joint(s.truth, body::kLeftShoulder, at::tensor({0.f, 0.f, 1.f}), 10 * kDeg);
  given.transl = s.truth.transl + at::tensor({0.03f, 0.f, 0.f});
  return given;
}

// How far `p` leaves the truth: the left arm's direction (degrees) and the pelvis (mm).
struct ArmAndPelvis {
  double arm_deg, pelvis_mm;
};
ArmAndPelvis from_the_truth(const Subject& s, const body::BodyParams& p) {
  const auto& model = s.rig->coarse;
  auto arm = [&](const body::BodyParams& q) {
    const auto j = model.pose(q).joints;
    return j[body::kLeftWrist] - j[body::kLeftShoulder];
  };
  auto pelvis = [&](const body::BodyParams& q) { return model.pose(q).joints[0]; };
  return {angle_between_deg(arm(p), arm(s.truth)),
          1000 * (pelvis(p) - pelvis(s.truth)).norm().item<double>()};
}

}  // namespace

TEST(BodyRefinement, RecoversASwungArmAndATranslation) {
  Subject& s = subject();
  const body::BodyParams given = swung_arm_and_shifted(s);
  const recon::BodyRefinement r =
      recon::refine_body(s.data.train, s.rig->coarse, given, recon::Stage1Config());
  EXPECT_NEAR(from_the_truth(s, given).arm_deg, 10, 1.5);  // what is to be found
  const ArmAndPelvis e = from_the_truth(s, r.params);
  std::cout << "arm " << e.arm_deg << "° and pelvis " << e.pelvis_mm << " mm from the truth\n";
  EXPECT_LE(e.arm_deg, 2.0);
  EXPECT_LE(e.pelvis_mm, 5.0);
  EXPECT_LT(r.silhouette_refined_px, r.silhouette_given_px);
  EXPECT_LT(r.loss_refined, r.loss_given);
  EXPECT_LE(r.self_intersections_refined, r.self_intersections_given);
  EXPECT_FALSE(r.kept_given);
}

// From the true body, steps of 20 cm in the translation end off it: the objective on all the
// views is higher there than at the given fit, which is kept as it was.
TEST(BodyRefinement, KeepsTheGivenFitWhenTheStepsEndAboveItsObjective) {
  Subject& s = subject();
  recon::Stage1Config cfg;
  cfg.body_iterations = 10;
  cfg.body_lr_translation = 0.2;
  const recon::BodyRefinement r = recon::refine_body(s.data.train, s.rig->coarse, s.truth, cfg);
  EXPECT_TRUE(r.kept_given);
  EXPECT_TRUE(r.params.transl.equal(s.truth.transl));
  EXPECT_TRUE(r.params.body_pose.equal(s.truth.body_pose));
  EXPECT_TRUE(r.params.betas.equal(s.truth.betas));
  EXPECT_EQ(r.loss_refined, r.loss_given);
  EXPECT_EQ(r.silhouette_refined_px, r.silhouette_given_px);
}

TEST(BodyRefinement, OnACudaDeviceTheArmAndTranslationAreRecoveredAsOnTheCpu) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "libtorch sees no CUDA device";
  Subject& s = subject();
  const auto& model = s.rig->coarse;
  const body::BodyParams given = swung_arm_and_shifted(s);
  const recon::Stage1Config cfg;
  const recon::BodyRefinement cpu = recon::refine_body(s.data.train, model, given, cfg);
  const recon::BodyRefinement cuda =
      recon::refine_body(s.data.train, model, given, cfg, nullptr, 0, at::Device(at::kCUDA, 0));
  EXPECT_TRUE(cuda.params.body_pose.is_cpu());
  EXPECT_TRUE(cuda.params.transl.is_cpu());
  EXPECT_FALSE(cuda.params.body_pose.requires_grad());
  // The same objective (the views, the body and the searches are the same data there).
  EXPECT_NEAR(cuda.loss_given, cpu.loss_given, 1e-4 * cpu.loss_given);
  // Float sums in another order over 800 steps: the same fit within noise, as good as the CPU's.
  const double apart_mm =
      1000 * (model.pose(cuda.params).vertices - model.pose(cpu.params).vertices)
                 .norm(2, 1)
                 .max()
                 .item<double>();
  std::cout << "CUDA and CPU refined bodies at most " << apart_mm << " mm apart\n";
  EXPECT_LE(apart_mm, 5.0);
  const ArmAndPelvis e = from_the_truth(s, cuda.params);
  EXPECT_LE(e.arm_deg, 2.0);
  EXPECT_LE(e.pelvis_mm, 5.0);
  EXPECT_NEAR(cuda.loss_refined, cpu.loss_refined, 0.1 * cpu.loss_refined);
  EXPECT_EQ(cuda.self_intersections_refined, cpu.self_intersections_refined);
}

// The garment term alone, at the true body and at the body with one thigh swung sideways inside
// its trouser leg (where no skin pixel sees it): lowest in the middle, so it pulls a leg towards
// the middle of its trouser leg.
TEST(BodyRefinement, GarmentTermIsLowestWithTheLegInTheMiddleOfItsTrousers) {
  Subject& s = subject();
  const recon::Stage1Config cfg = only_term(&recon::Stage1Config::body_lambda_garment);
  ASSERT_GT(cfg.body_lambda_garment, 0);  // on by default
  auto garment_term = [&](double degrees) {
    const body::BodyParams p =
        rotated_joint(s.truth, body::kLeftHip, at::tensor({0.f, 0.f, 1.f}), degrees * kDeg);
    return recon::refine_body(s.data.train, s.rig->coarse, p, cfg).loss_given;
  };
  const double middle = garment_term(0);
  for (double degrees : {-4.0, -2.0, 2.0, 4.0}) {
    const double swung = garment_term(degrees);
    std::cout << "garment term, thigh swung " << degrees << "°: " << swung << " (0°: " << middle
              << ")\n";
    EXPECT_GT(swung, middle) << degrees << "°";
  }
}

// The contour term alone, at the true body and with its shoulders or its stature changed (the
// bare forearms and hands move sideways or up): lowest at the truth.
TEST(BodyRefinement, ContourTermIsLowestAtTheTrueShape) {
  Subject& s = subject();
  const recon::Stage1Config cfg = only_term(&recon::Stage1Config::body_lambda_contour);
  ASSERT_GT(cfg.body_lambda_contour, 0);  // on by default
  auto contour_term = [&](int beta, double change) {
    body::BodyParams p = s.truth;
    p.betas = s.truth.betas.clone();
    p.betas[beta] += change;
    return recon::refine_body(s.data.train, s.rig->coarse, p, cfg).loss_given;
  };
  const double truth = contour_term(0, 0);
  for (int beta : {0, 2}) {  // stature (10 cm a unit), shoulder width (5 cm a unit)
    for (double change : {-0.2, -0.1, 0.1, 0.2}) {
      const double changed = contour_term(beta, change);
      std::cout << "contour term, beta " << beta << " " << change << ": " << changed
                << " (truth: " << truth << ")\n";
      EXPECT_GT(changed, truth) << "beta " << beta << " " << change;
    }
  }
}

TEST(BodyRefinement, LeavesAnUnobservedJointWhereItWas) {
  Subject& s = subject();
  const auto& model = s.rig->coarse;
  // The left hand inside a mitten: in every view the hand's box is garment, never skin.
  std::vector<recon::View> views = s.data.train;
  const auto weights = model.skinning_weights();
  const auto hand = (weights.slice(1, body::kLeftHandFirst, body::kLeftHandFirst + 15).sum(1) +
                     weights.select(1, body::kLeftWrist)) > 0.5;
  const auto hand_points = model.pose(s.truth).vertices.index_select(0, hand.nonzero().view(-1));
  for (auto& v : views) {
    v.mask = v.mask.clone();
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    for (std::int64_t i = 0; i < hand_points.size(0); ++i) {
      const auto p =
          v.camera.project({hand_points[i][0].item<double>(), hand_points[i][1].item<double>(),
                            hand_points[i][2].item<double>()});
      x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y),
      y1 = std::max(y1, p.y);
    }
    const int pad = 6;
    v.mask.slice(0, std::max(0, int(y0) - pad), std::min(v.camera.height, int(y1) + pad + 1))
        .slice(1, std::max(0, int(x0) - pad), std::min(v.camera.width, int(x1) + pad + 1))
        .fill_(kOuter);
  }
  const body::BodyParams given =
      rotated_joint(s.truth, body::kLeftWrist, at::tensor({1.f, 0.f, 0.f}), 15 * kDeg);
  const recon::BodyRefinement r = recon::refine_body(views, model, given, recon::Stage1Config());
  auto wrist = [](const body::BodyParams& p) {
    return p.body_pose.narrow(0, 3 * (body::kLeftWrist - 1), 3);
  };
  EXPECT_LE((wrist(r.params) - wrist(given)).norm().item<double>() / kDeg, 1.0);
}

TEST(BodyRefinement, OffKeepsTheGivenFitAndWritesNoSecondBody) {
  Subject& s = subject();
  test::TempDir out("dama_body_fit_off");
  recon::ReconstructOptions o;
  o.data = s.dir.path();
  o.out = out / "avatar";
  o.config = recon::preset_config("test");
  o.config.stage1.refine_body = false;
  o.config.stage1.iterations = 2;
  o.config.stage3.iterations_per_layer = 1;
  o.config.stage3.joint_iterations = 1;
  recon::reconstruct(o);
  const auto a = avatar::load_avatar(o.out);
  EXPECT_FALSE(a.body.given_params.has_value());
  EXPECT_FALSE(fs::exists(o.out / "body_given.npz"));
  const auto given = body::read_body_params_npz(s.dataset.body_params_path());
  EXPECT_TRUE(at::equal(a.body.params.body_pose, given.body_pose));
  EXPECT_TRUE(at::equal(a.body.params.transl, given.transl));

  o.out = out / "refined";
  o.config.stage1.refine_body = true;
  recon::reconstruct(o);
  const auto b = avatar::load_avatar(o.out);
  ASSERT_TRUE(b.body.given_params.has_value());
  EXPECT_TRUE(at::equal(b.body.given_params->body_pose, given.body_pose));
}
