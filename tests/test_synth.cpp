// Synthetic clothed-avatar scenes: subjects, patterns, garments (layering, non-intersection),
// rendering (labels = front-most surface) and the dataset writer (validation, determinism).
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "dama/body/builtin.h"
#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/geometry/mesh_checks.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/rotation.h"
#include "dama/io/dataset.h"
#include "dama/io/image.h"
#include "dama/io/mesh_import.h"
#include "dama/io/mesh_io.h"
#include "dama/synth/garments.h"
#include "dama/synth/scene.h"
#include "dama/synth/subject.h"
#include "dama/synth/synth_body.h"
#include "dama/synth/synthesize.h"
#include "support/test_support.h"

using namespace dama;
using namespace dama::synth;
namespace fs = std::filesystem;

namespace {

// A small built-in body keeps the tests fast.
const body::BodyModel& small_body() {
  static const body::BodyModel model = [] {
    body::BuiltinOptions o;
    o.target_faces = 12000;
    return body::make_builtin_body(o);
  }();
  return model;
}

struct Dressed {
  SubjectSpec subject;
  BodySurface surface;
  DressedAvatar avatar;
};

// Dressed subjects, built once per process.
const Dressed& dressed(int id) {
  static std::map<int, Dressed> cache;
  auto it = cache.find(id);
  if (it == cache.end()) {
    Dressed d;
    d.subject = make_subject(id, 0);
    d.surface = body_surface(small_body(), subject_body_params(d.subject));
    d.avatar = dress_body(d.surface, d.subject);
    it = cache.emplace(id, std::move(d)).first;
  }
  return it->second;
}

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

SynthOptions tiny_options(int subject) {
  SynthOptions o;
  o.subject = subject;
  o.resolution = 64;
  o.supersample = 2;
  o.rig.train_views = 4;
  o.rig.test_views = 2;
  o.samples = 2000;
  o.body_faces = 12000;
  return o;
}

// Möller–Trumbore ray/triangle distance (−1 when missed), double precision.
double ray_triangle(const geometry::Vec3& o, const geometry::Vec3& d, const geometry::Vec3& a,
                    const geometry::Vec3& b, const geometry::Vec3& c) {
  using geometry::cross;
  using geometry::dot;
  const geometry::Vec3 e1 = b - a, e2 = c - a, p = cross(d, e2);
  const double det = dot(e1, p);
  if (std::abs(det) < 1e-14) return -1;
  const double inv = 1.0 / det;
  const geometry::Vec3 t = o - a;
  const double u = dot(t, p) * inv;
  if (u < 0 || u > 1) return -1;
  const geometry::Vec3 q = cross(t, e1);
  const double v = dot(d, q) * inv;
  if (v < 0 || u + v > 1) return -1;
  const double dist = dot(e2, q) * inv;
  return dist > 0 ? dist : -1;
}

}  // namespace

// ---- subjects and patterns ----------------------------------------------------------------

TEST(SynthSubjects, CoverEveryGarmentCombinationTheBenchmarkNeeds) {
  int outer = 0, open = 0, closed = 0, hair = 0, bald = 0, shorts = 0, trousers = 0, tee = 0,
      longsleeve = 0;
  std::set<PatternKind> patterns;
  for (int k = 0; k < kNumSubjects; ++k) {
    const SubjectSpec s = make_subject(k);
    EXPECT_TRUE(s.has(GarmentKind::kShoes));
    if (s.has(GarmentKind::kJacket)) {
      ++outer;
      (s.find(GarmentKind::kJacket)->open_front ? open : closed) += 1;
    }
    (s.has(GarmentKind::kHair) ? hair : bald) += 1;
    shorts += s.has(GarmentKind::kShorts);
    trousers += s.has(GarmentKind::kTrousers);
    tee += s.has(GarmentKind::kTShirt);
    longsleeve += s.has(GarmentKind::kLongSleeve);
    for (const auto& g : s.garments) patterns.insert(g.pattern.kind);
    // Stacking order: labels follow the default order (shoes, lower, upper, outer, hair).
    std::vector<int> order;
    for (const auto& g : s.garments) order.push_back(g.label());
    const auto& def = default_layer_order();
    std::vector<int> rank;
    for (int l : order) rank.push_back(std::find(def.begin(), def.end(), l) - def.begin());
    EXPECT_TRUE(std::is_sorted(rank.begin(), rank.end())) << "subject " << k;
  }
  EXPECT_GE(kNumSubjects, 8);
  EXPECT_GT(open, 0);
  EXPECT_GT(closed, 0);
  EXPECT_GT(kNumSubjects - outer, 0);
  EXPECT_GT(hair, 0);
  EXPECT_GT(bald, 0);
  EXPECT_GT(shorts, 0);
  EXPECT_GT(trousers, 0);
  EXPECT_GT(tee, 0);
  EXPECT_GT(longsleeve, 0);
  EXPECT_EQ(patterns.size(), 4u);
}

TEST(SynthSubjects, AreDeterministicAndVaryWithTheSeed) {
  const SubjectSpec a = make_subject(3, 7), b = make_subject(3, 7), c = make_subject(3, 8);
  EXPECT_EQ(a.describe(), b.describe());
  EXPECT_NE(a.describe(), c.describe());
  EXPECT_NE(make_subject(2).describe(), make_subject(5).describe());
  EXPECT_DAMA_ERROR(make_subject(kNumSubjects), "--subject");
  EXPECT_DAMA_ERROR(make_subject(-1), "--subject");
}

TEST(SynthPatterns, StripesAlternateAndSolidIsUniform) {
  Pattern p;
  p.kind = PatternKind::kStripes;
  p.base = {0.1, 0.1, 0.1};
  p.accent = {0.9, 0.9, 0.9};
  p.period = 0.1;
  p.duty = 0.5;
  const PatternSampler stripes(p);
  PatternCoords in_accent, in_base;
  in_accent.along = 0.025;  // a quarter period: inside the accent band
  in_base.along = 0.075;
  EXPECT_GT(stripes(in_accent)[0], 0.75);
  EXPECT_LT(stripes(in_base)[0], 0.25);
  in_accent.along += 3 * p.period;  // periodic
  EXPECT_GT(stripes(in_accent)[0], 0.75);
  p.kind = PatternKind::kSolid;
  const PatternSampler solid(p);
  EXPECT_NEAR(solid(in_accent)[1], 0.1, 0.01);
  EXPECT_NEAR(solid(in_base)[1], 0.1, 0.01);
}

TEST(SynthPatterns, ChecksMixBothColoursAndNoiseIsSmoothButVaried) {
  Pattern p;
  p.kind = PatternKind::kChecks;
  p.base = {0, 0, 0};
  p.accent = {1, 1, 1};
  p.period = 0.1;
  const PatternSampler checks(p);
  PatternCoords both, none, one;
  both.along = both.around = 0.025;
  none.along = none.around = 0.075;
  one.along = 0.025;
  one.around = 0.075;
  EXPECT_GT(checks(both)[0], 0.9);
  EXPECT_LT(checks(none)[0], 0.1);
  EXPECT_NEAR(checks(one)[0], 0.5, 0.1);
  p.kind = PatternKind::kNoise;
  p.feature = 0.05;
  const PatternSampler noise(p);
  double lo = 1, hi = 0, max_step = 0, last = -1;
  for (int i = 0; i < 800; ++i) {
    PatternCoords c;
    c.rest = {0.001 * i, 0.3, 0.1};
    const double v = noise(c)[0];
    lo = std::min(lo, v), hi = std::max(hi, v);
    if (last >= 0) max_step = std::max(max_step, std::abs(v - last));
    last = v;
  }
  EXPECT_GT(hi - lo, 0.5);    // both colours appear over 80 cm
  EXPECT_LT(max_step, 0.15);  // and it changes smoothly over 1 mm
}

// ---- garments -----------------------------------------------------------------------------

TEST(SynthGarments, EveryLayerIsOutsideTheBodyAndOutsideEveryInnerLayer) {
  for (int id : {2, 3, 6}) {  // subjects with jackets (closed / open) and hair
    const Dressed& d = dressed(id);
    const auto& garments = d.avatar.garments;
    ASSERT_EQ(garments.size(), d.subject.garments.size());
    // Independent re-check with the exact signed distance to the true posed body.
    const geometry::MeshDistance body(d.surface.posed_vertices, d.surface.faces);
    for (const auto& g : garments) {
      const double min_sd = body.signed_distance(g.mesh.vertices).min().item<double>();
      EXPECT_GT(min_sd, 0.0005) << "subject " << id << " " << garment_kind_name(g.spec.kind);
    }
    // Outer layers are outside the closed space between the body and each inner layer.
    for (std::size_t i = 0; i < garments.size(); ++i) {
      const geometry::TriMesh shell = garment_shell(d.avatar.body, garments[i]);
      const geometry::TopologyReport topo = geometry::check_topology(shell.vertices, shell.faces);
      ASSERT_TRUE(topo.watertight()) << topo.summary();
      const geometry::MeshDistance inner(shell.vertices, shell.faces);
      for (std::size_t j = i + 1; j < garments.size(); ++j) {
        const double min_sd = inner.signed_distance(garments[j].mesh.vertices).min().item<double>();
        EXPECT_GT(min_sd, 0.0005) << "subject " << id << ": "
                                  << garment_kind_name(garments[j].spec.kind) << " over "
                                  << garment_kind_name(garments[i].spec.kind);
      }
    }
    // No triangle of any garment crosses the body or another garment.
    std::vector<at::Tensor> v = {d.surface.posed_vertices}, f = {d.surface.faces};
    int64_t offset = d.surface.posed_vertices.size(0);
    for (const auto& g : garments) {
      v.push_back(g.mesh.vertices);
      f.push_back(g.mesh.faces + offset);
      offset += g.mesh.num_vertices();
    }
    std::vector<int64_t> face_start = {0};
    for (const auto& fi : f) face_start.push_back(face_start.back() + fi.size(0));
    auto owner = [&](int64_t face) {
      return std::upper_bound(face_start.begin(), face_start.end(), face) - face_start.begin() - 1;
    };
    const auto all = geometry::find_self_intersections(torch::cat(v), torch::cat(f), 1 << 22);
    ASSERT_EQ(all.pairs.size(0), all.count);
    int64_t between_meshes = 0;
    for (int64_t q = 0; q < all.count; ++q) {
      between_meshes +=
          owner(all.pairs[q][0].item<int64_t>()) != owner(all.pairs[q][1].item<int64_t>());
    }
    EXPECT_EQ(between_meshes, 0) << "subject " << id;
  }
}

TEST(SynthGarments, OuterLayersSitAboveInnerOnesWithAClearGap) {
  const Dressed& d = dressed(2);  // t-shirt under a closed jacket
  const auto& gs = d.avatar.garments;
  const GarmentMesh* upper = nullptr;
  const GarmentMesh* outer = nullptr;
  for (const auto& g : gs) {
    if (g.label() == kUpper) upper = &g;
    if (g.label() == kOuter) outer = &g;
  }
  ASSERT_TRUE(upper && outer);
  // On shared body vertices (same normal ray) the jacket is further out, by millimetres.
  std::map<int64_t, float> upper_offset;
  for (std::size_t i = 0; i < upper->base_vertex.size(); ++i)
    upper_offset[upper->base_vertex[i]] = upper->offset[i];
  int shared = 0, ordered = 0;
  std::vector<float> gaps;
  for (std::size_t i = 0; i < outer->base_vertex.size(); ++i) {
    auto it = upper_offset.find(outer->base_vertex[i]);
    if (it == upper_offset.end()) continue;
    ++shared;
    ordered += outer->offset[i] > it->second;
    gaps.push_back(outer->offset[i] - it->second);
  }
  ASSERT_GT(shared, 1000);
  EXPECT_EQ(ordered, shared);
  std::sort(gaps.begin(), gaps.end());
  EXPECT_GT(gaps[gaps.size() / 2], 0.005);  // median gap above 5 mm
}

TEST(SynthGarments, RegionsAreManifoldAndCoverTheExpectedBodyParts) {
  const Dressed& d = dressed(1);  // long sleeves, shorts, bald
  const BodyFrame& body = d.avatar.body;
  for (const auto& g : d.avatar.garments) {
    const auto topo = geometry::check_topology(g.mesh.vertices, g.mesh.faces);
    EXPECT_TRUE(topo.manifold()) << garment_kind_name(g.spec.kind) << ": " << topo.summary();
    EXPECT_TRUE(topo.oriented());
    EXPECT_GT(topo.boundary_edges, 0);  // an open surface
  }
  // The head is skin (no hair); the hands are skin (the sleeves end before the wrist).
  int64_t head_covered = 0, head = 0;
  for (int64_t f = 0; f < body.num_faces; ++f) {
    const auto& t = body.faces[f];
    if (body.frame[t[0]].part != BodyPart::kHead) continue;
    ++head;
    head_covered += d.avatar.covered[f];
  }
  EXPECT_GT(head, 100);
  EXPECT_EQ(head_covered, 0);
}

// ---- fitted body --------------------------------------------------------------------------

TEST(SynthBody, FittingNoiseIsZeroWhenAskedAndAFewDegreesByDefault) {
  const SubjectSpec s = make_subject(4);
  const body::BodyParams truth = subject_body_params(s);
  FitNoise none;
  none.rotation_deg = none.shape = none.translation = 0;
  const body::BodyParams same = fitted_body_params(truth, small_body(), none, 1);
  EXPECT_TRUE(torch::equal(same.body_pose, truth.body_pose));
  EXPECT_TRUE(torch::equal(same.betas, truth.betas));
  const body::BodyParams fit = fitted_body_params(truth, small_body(), FitNoise{}, 1);
  // Relative rotation angle per joint.
  const auto rt = geometry::axis_angle_to_matrix(truth.body_pose.view({21, 3}));
  const auto rf = geometry::axis_angle_to_matrix(fit.body_pose.view({21, 3}));
  const auto rel = geometry::matrix_to_axis_angle(torch::matmul(rf, rt.transpose(1, 2))).norm(2, 1);
  const double mean_deg = rel.mean().item<double>() * 180 / M_PI;
  EXPECT_GT(mean_deg, 1.0);
  EXPECT_LT(mean_deg, 6.0);
  EXPECT_FALSE(torch::equal(fit.betas, truth.betas));
  EXPECT_LT((fit.betas - truth.betas).abs().max().item<double>(), 2.0);
  EXPECT_DAMA_ERROR(fitted_body_params(truth, small_body(), FitNoise{-1, 0, 0}, 1), "--fit-noise");
}

// ---- rendering ----------------------------------------------------------------------------

TEST(SynthRender, LabelsAreTheLabelOfTheFrontMostSurface) {
  const Dressed& d = dressed(6);  // open jacket over a t-shirt, long hair
  const AvatarMesh mesh = avatar_mesh(d.avatar);
  RigOptions ro;
  ro.width = ro.height = 96;
  ro.train_views = 3;
  ro.test_views = 1;
  const Rig rig = make_rig(mesh.input.vertices, ro);
  const auto V = mesh.input.vertices.to(torch::kDouble).contiguous();
  const auto F = mesh.input.faces.contiguous();
  const auto L = mesh.input.face_labels.contiguous();
  const double* pv = V.data_ptr<double>();
  const int64_t* pf = F.data_ptr<int64_t>();
  auto vert = [&](int64_t i) { return geometry::Vec3{pv[3 * i], pv[3 * i + 1], pv[3 * i + 2]}; };
  std::map<int, int> seen;
  for (const RigView& view : rig.views) {
    const ViewImages img = render_view(mesh, view.camera, 2);
    const auto labels = img.labels.accessor<uint8_t, 2>();
    // Brute-force ray casting through every 7th pixel: the nearest triangle's label.
    int checked = 0, agree = 0;
    for (int r = 3; r < 96; r += 7) {
      for (int c = 3; c < 96; c += 7) {
        const geometry::Vec3 o = view.camera.centre();
        const geometry::Vec3 dir =
            geometry::normalized(view.camera.unproject(c + 0.5, r + 0.5, 1.0) - o);
        double best = 1e300;
        int label = 0;
        for (int64_t f = 0; f < F.size(0); ++f) {
          const double t =
              ray_triangle(o, dir, vert(pf[3 * f]), vert(pf[3 * f + 1]), vert(pf[3 * f + 2]));
          if (t > 0 && t < best) best = t, label = static_cast<int>(L[f].item<int64_t>());
        }
        ++checked;
        agree += labels[r][c] == label;
        ++seen[label];
      }
    }
    EXPECT_GE(agree, checked - 2) << view.camera.name;  // edge-on ties may differ
  }
  // The views show background, skin, hair, shoes and all three clothing layers.
  for (int l : {kBackground, kSkin, kHair, kShoes, kUpper, kLower, kOuter})
    EXPECT_GT(seen[l], 0) << label_name(l);
}

// ---- dataset ------------------------------------------------------------------------------

// An inner layer 1 mm behind an outer one (within the 2 mm depth tolerance) is not seen where the
// outer one covers it; where its own faces are in front it is, also from a neighbouring face.
TEST(SynthRender, VisibleSamplesExcludeAnInnerLayerJustUnderAnotherOne) {
  const geometry::Camera cam = geometry::look_at({0, 0, 0}, {0, 0, 1}, {0, 1, 0}, 60.0, 8, 8);
  const int64_t n = 64;
  SurfaceSamples inner;
  inner.points = at::zeros({n, 3}, at::kFloat);
  inner.faces = at::zeros({n}, at::kLong);
  for (int64_t i = 0; i < n; ++i) {
    inner.points[i][0] = -0.8 + 1.6 * static_cast<double>(i % 8 + 0.5) / 8;
    inner.points[i][1] = -0.8 + 1.6 * static_cast<double>(i / 8 + 0.5) / 8;
    inner.points[i][2] = 2.0;
    inner.faces[i] = i % 2;  // two faces of the inner layer
  }
  ViewImages view;
  view.depth = at::full({8, 8, 1}, 2.0f);
  view.face_id = at::full({8, 8}, 3, at::kLong);  // the inner layer's AvatarMesh face 3 ...
  int64_t covered = 0;
  for (int64_t i = 0; i < n; ++i) {
    const auto q =
        cam.project({inner.points[i][0].item<double>(), inner.points[i][1].item<double>(), 2.0});
    const int col = static_cast<int>(std::floor(q.x)), row = static_cast<int>(std::floor(q.y));
    ASSERT_TRUE(col >= 0 && col < 8 && row >= 0 && row < 8);
    if (col < 4) {  // ... except where the outer layer (AvatarMesh face 7) lies 1 mm in front
      view.face_id[row][col] = 7;
      view.depth[row][col][0] = 1.999f;
      ++covered;
    }
  }
  ASSERT_GT(covered, 0);
  const at::Tensor seen = visible_samples(inner, {3, 4}, {cam}, {view});
  for (int64_t i = 0; i < n; ++i) {
    const auto q =
        cam.project({inner.points[i][0].item<double>(), inner.points[i][1].item<double>(), 2.0});
    const int col = static_cast<int>(std::floor(q.x));
    EXPECT_EQ(seen[i].item<bool>(), col >= 4) << i;
  }
  // The union of both layers sees everything (the outer face is its own).
  EXPECT_TRUE(visible_samples(inner, {3, 7}, {cam}, {view}).all().item<bool>());
}

TEST(SynthDataset, PassesValidationAndHoldsTheGroundTruth) {
  test::TempDir dir("synth");
  const SynthOptions o = tiny_options(2);
  const SynthReport r = synthesize(o, dir.path());
  EXPECT_GE(r.radius, 1.5);
  const io::Dataset ds = io::read_dataset(dir.path());
  EXPECT_EQ(ds.views.size(), 6u);
  EXPECT_EQ(ds.split_indices("train").size(), 4u);
  EXPECT_EQ(ds.split_indices("test").size(), 2u);
  EXPECT_EQ(ds.labels, label_names());
  const at::Tensor image = ds.load_image(0);
  EXPECT_EQ(image.size(0), 64);
  EXPECT_EQ(image.size(2), 3);
  const at::Tensor mask = ds.load_mask(0);
  // Background is white in the RGB and 0 in the mask, and the subject is framed (no label on
  // the image border).
  EXPECT_EQ(mask[0][0].item<int>(), 0);
  EXPECT_NEAR(image[0][0][0].item<float>(), 1.0, 1e-6);
  EXPECT_EQ(mask.select(0, 0).max().item<int>(), 0);
  EXPECT_EQ(mask.select(0, 63).max().item<int>(), 0);
  EXPECT_GT((mask > 0).sum().item<int64_t>(), 200);
  for (const char* f : {"gt/body.ply", "gt/body.npz", "gt/skin.ply", "gt/full.ply", "gt/upper.ply",
                        "gt/lower.ply", "gt/outer.ply", "gt/shoes.ply", "gt/hair.ply",
                        "gt/samples_full.ply", "gt/samples_upper.ply", "body.npz", "synth.json"}) {
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  }
  const io::MeshData samples = io::read_ply_mesh(dir / "gt/samples_upper.ply");
  EXPECT_EQ(samples.vertices.size(0), 2000);
  const io::MeshData full_samples = io::read_ply_mesh(dir / "gt/samples_full.ply");
  EXPECT_GT(full_samples.vertices.size(0), 500);
  EXPECT_LT(full_samples.vertices.size(0), 2000);  // hidden layers are not in the "scan"
  // Each layer's seen part is a subset of its samples; the closed jacket hides the t-shirt: it is
  // seen at most where a mask shows it.
  const io::MeshData seen_upper = io::read_ply_mesh(dir / "gt/visible_upper.ply");
  const io::MeshData seen_outer = io::read_ply_mesh(dir / "gt/visible_outer.ply");
  int64_t upper_pixels = 0;
  for (std::size_t v = 0; v < ds.views.size(); ++v) {
    upper_pixels += (ds.load_mask(static_cast<int>(v)) == kUpper).sum().item<int64_t>();
  }
  if (upper_pixels == 0) {
    EXPECT_EQ(seen_upper.vertices.size(0), 0);
  }
  EXPECT_GT(seen_outer.vertices.size(0), 200);
  EXPECT_LT(seen_upper.vertices.size(0), seen_outer.vertices.size(0) / 10);
  EXPECT_LT(seen_outer.vertices.size(0), 2000);
  if (seen_upper.vertices.size(0) > 0) {
    const at::Tensor d = at::cdist(seen_upper.vertices, samples.vertices).amin(1);
    EXPECT_LT(d.max().item<double>(), 1e-6);
  }
  const io::MeshData outer_samples = io::read_ply_mesh(dir / "gt/samples_outer.ply");
  const at::Tensor d = at::cdist(seen_outer.vertices, outer_samples.vertices).amin(1);
  EXPECT_LT(d.max().item<double>(), 1e-6);
  // The fitted body differs from the truth; the truth is in gt/.
  EXPECT_NE(read_bytes(dir / "body.npz"), read_bytes(dir / "gt/body.npz"));
}

TEST(SynthDataset, SameSeedGivesByteIdenticalFiles) {
  test::TempDir a("synth_a"), b("synth_b"), c("synth_c");
  SynthOptions o = tiny_options(6);
  synthesize(o, a.path());
  synthesize(o, b.path());
  o.seed = 1;
  synthesize(o, c.path());
  int files = 0;
  for (const auto& e : fs::recursive_directory_iterator(a.path())) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), a.path());
    EXPECT_EQ(read_bytes(e.path()), read_bytes(b.path() / rel)) << rel;
    ++files;
  }
  EXPECT_GT(files, 20);
  EXPECT_NE(read_bytes(a / "images/train_000.png"), read_bytes(c / "images/train_000.png"));
}

TEST(SynthDataset, ExportGlbHoldsTheRenderedBodyAndGarmentsAsNamedMeshes) {
  test::TempDir dir("synth_glb");
  SynthOptions o = tiny_options(2);
  o.export_glb = true;
  const SynthReport r = synthesize(o, dir.path());
  ASSERT_TRUE(fs::exists(dir / "subject.glb"));
  const io::ImportedScene scene = io::import_scene(dir / "subject.glb");
  const SubjectSpec subject = make_subject(2, 0);
  ASSERT_EQ(scene.meshes.size(), 1 + subject.garments.size());
  // assimp's glTF importer appends a default material.
  EXPECT_EQ(scene.num_materials, static_cast<int64_t>(scene.meshes.size()) + 1);
  const std::map<GarmentKind, std::string> names = {
      {GarmentKind::kTShirt, "TShirt"},     {GarmentKind::kLongSleeve, "LongSleeveShirt"},
      {GarmentKind::kTrousers, "Trousers"}, {GarmentKind::kShorts, "Shorts"},
      {GarmentKind::kJacket, "Jacket"},     {GarmentKind::kShoes, "Shoes"},
      {GarmentKind::kHair, "Hair"}};
  EXPECT_EQ(scene.meshes[0].name, "Body");
  EXPECT_EQ(scene.meshes[0].num_faces, r.body_faces);
  int64_t faces = 0;
  for (std::size_t i = 0; i < scene.meshes.size(); ++i) {
    const io::ImportedMesh& m = scene.meshes[i];
    if (i > 0) {
      EXPECT_EQ(m.name, names.at(subject.garments[i - 1].kind));
    }
    EXPECT_TRUE(m.has_colors) << m.name;
    EXPECT_GT(m.num_faces, 0) << m.name;
    faces += m.num_faces;
  }
  EXPECT_EQ(faces, r.body_faces + r.garment_faces);
  // Metres, y up: the body stands about 1.5–2 m tall.
  const at::Tensor y = scene.meshes[0].vertices.select(1, 1);
  EXPECT_GT((y.max() - y.min()).item<double>(), 1.3);
  EXPECT_LT((y.max() - y.min()).item<double>(), 2.2);
}
