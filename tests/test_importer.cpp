// `dama import`: reading part meshes (textures, transforms), labelling parts (rules, per-face
// maps, name heuristics), units and axes, the body fit from no knowledge of the body, and the
// round trip through a GLB exported by `dama synth`.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <cstdio>
#include <fstream>

#include "dama/body/builtin.h"
#include "dama/body/skeleton.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/labels.h"
#include "dama/geometry/camera.h"
#include "dama/geometry/trimesh.h"
#include "dama/importer/body_fit.h"
#include "dama/importer/import_subject.h"
#include "dama/importer/part_labels.h"
#include "dama/importer/placement.h"
#include "dama/importer/subject_mesh.h"
#include "dama/io/dataset.h"
#include "dama/io/gltf.h"
#include "dama/io/image.h"
#include "dama/io/npz.h"
#include "dama/render/mesh_renderer.h"
#include "dama/synth/synthesize.h"
#include "support/test_support.h"

using namespace dama;
using namespace dama::importer;
namespace fs = std::filesystem;

namespace {

Part named_part(const std::string& node, const std::string& mesh, const std::string& material,
                int64_t triangles = 2) {
  Part p;
  p.node = node;
  p.mesh = mesh;
  p.material = material;
  p.vertices = torch::rand({triangles + 2, 3});
  std::vector<int64_t> f;
  for (int64_t t = 0; t < triangles; ++t) f.insert(f.end(), {t, t + 1, t + 2});
  p.faces = torch::tensor(f).view({-1, 3});
  p.colors = torch::ones({triangles + 2, 3});
  return p;
}

SubjectMesh subject_of(std::vector<Part> parts) {
  SubjectMesh s;
  s.source = "subject.glb";
  s.parts = std::move(parts);
  return s;
}

}  // namespace

TEST(ImportLabels, NamesSplitIntoWordsAndKeywordsDecideGarmentsBeforeSkin) {
  EXPECT_EQ(name_words("LongSleeveShirt_01"),
            (std::vector<std::string>{"long", "sleeve", "shirt"}));
  EXPECT_EQ(name_words("TShirt"), (std::vector<std::string>{"t", "shirt"}));
  EXPECT_EQ(name_words("HEAD.geo"), (std::vector<std::string>{"head", "geo"}));
  EXPECT_EQ(heuristic_label("Body"), kSkin);
  EXPECT_EQ(heuristic_label("TShirt"), kUpper);
  EXPECT_EQ(heuristic_label("BodyShirt"), kUpper);
  EXPECT_EQ(heuristic_label("Trousers"), kLower);
  EXPECT_EQ(heuristic_label("Shorts"), kLower);
  EXPECT_EQ(heuristic_label("Shoes"), kShoes);
  EXPECT_EQ(heuristic_label("left_boot"), kShoes);
  EXPECT_EQ(heuristic_label("Hair_Long"), kHair);
  EXPECT_EQ(heuristic_label("DenimJacket"), kOuter);
  EXPECT_EQ(heuristic_label("Armature"), 0);  // not "arm"
  EXPECT_EQ(heuristic_label("Topology"), 0);  // not "top"
  std::string keyword;
  EXPECT_EQ(heuristic_label("mesh_Jeans", &keyword), kLower);
  EXPECT_EQ(keyword, "jean");
}

TEST(ImportLabels, TheFirstMatchingRuleWinsAndUnmatchedPartsAreListed) {
  test::TempDir dir("dama_import_rules");
  const SubjectMesh s = subject_of({named_part("Torso", "Torso_0", "Skin_mat", 2),
                                    named_part("Torso", "Torso_1", "Blue", 3),
                                    named_part("Head", "Head_0", "Skin_mat", 1)});
  const fs::path rules = dir / "parts.json";
  std::ofstream(rules) << R"([{"material": "skin*", "label": "skin"},
                              {"node": "*Torso*", "label": "upper"}])";
  const Labelling l = label_parts(s, {rules, {}});
  ASSERT_EQ(l.face_labels.size(0), 6);
  EXPECT_TRUE(torch::equal(l.face_labels, torch::tensor({1, 1, 4, 4, 4, 1}, torch::kLong)));
  EXPECT_EQ(l.decisions[1].reason, "rule 2 (node *Torso*)");
  EXPECT_NE(l.table().find("Torso/Torso_1 [Blue]"), std::string::npos);

  std::ofstream(rules) << R"([{"node": "Torso", "label": "upper"}])";
  try {
    label_parts(s, {rules, {}});
    ADD_FAILURE() << "an unmatched part must be an error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("parts.json"), std::string::npos) << m;
    EXPECT_NE(m.find("Head/Head_0 [Skin_mat]"), std::string::npos) << m;
  }
  const Labelling ignored = label_parts(s, {rules, {"Head*"}});
  EXPECT_EQ(ignored.face_labels[5].item<int64_t>(), 0);

  std::ofstream(rules) << R"([{"node": "Torso", "label": "cape"}])";
  EXPECT_DAMA_ERROR(label_parts(s, {rules, {}}), "unknown label");
  std::ofstream(rules) << R"([{"nodes": "Torso", "label": "upper"}])";
  EXPECT_DAMA_ERROR(label_parts(s, {rules, {}}), "unknown key 'nodes'");
  EXPECT_DAMA_ERROR(label_parts(subject_of({named_part("Thing", "", "")}), {}),
                    "have no name that says what they are: Thing");
}

TEST(ImportLabels, APerFaceMapMustHaveOneKnownLabelPerFace) {
  test::TempDir dir("dama_import_npy");
  const SubjectMesh s = subject_of({named_part("a", "", "", 2), named_part("b", "", "", 2)});
  const fs::path map = dir / "labels.npy";
  io::write_npy(map, torch::tensor({1, 4, 5, 5}, torch::kUInt8));
  const Labelling l = label_parts(s, {map, {}});
  EXPECT_TRUE(torch::equal(l.face_labels, torch::tensor({1, 4, 5, 5}, torch::kLong)));
  EXPECT_EQ(l.decisions[1].label, kLower);
  io::write_npy(map, torch::tensor({1, 4, 5}, torch::kUInt8));
  EXPECT_DAMA_ERROR(label_parts(s, {map, {}}), "has 3 labels for 4 faces");
  io::write_npy(map, torch::tensor({1, 4, 9, 1}, torch::kUInt8));
  EXPECT_DAMA_ERROR(label_parts(s, {map, {}}), "face 2 has label 9");
}

TEST(ImportPlacement, ZUpCentimetresBecomeYUpMetresOnTheFloor) {
  Part p = named_part("body", "", "", 1);
  // A 170 cm tall column, z up, standing at z = 10 and off-centre in x, y.
  p.vertices = torch::tensor({{30.f, 40.f, 10.f}, {50.f, 40.f, 10.f}, {40.f, 45.f, 180.f}});
  SubjectMesh s = subject_of({p});
  const Placement pl = place_subject(s, {"z", 0});
  EXPECT_DOUBLE_EQ(pl.scale, 0.01);
  EXPECT_NE(pl.scale_reason.find("centimetres"), std::string::npos);
  EXPECT_NEAR(pl.height_m, 1.7, 1e-6);
  const at::Tensor v = s.parts[0].vertices;
  EXPECT_NEAR(v.select(1, 1).min().item<float>(), 0.f, 1e-6);
  EXPECT_NEAR(v.select(1, 1).max().item<float>(), 1.7f, 1e-5);
  // z-up → y-up maps file y to −z: the top vertex had the largest file y (45, centre 42.5).
  EXPECT_NEAR(v[2][2].item<float>(), -0.025f, 1e-5);
  EXPECT_NEAR(v[0][0].item<float>(), -0.1f, 1e-5);

  SubjectMesh giant = subject_of({p});
  EXPECT_DAMA_ERROR(place_subject(giant, {"y", 0}), "cannot tell the units");
  SubjectMesh bad = subject_of({p});
  EXPECT_DAMA_ERROR(place_subject(bad, {"w", 0}), "--up");
  SubjectMesh unsigned_axis = subject_of({p});
  EXPECT_DAMA_ERROR(place_subject(unsigned_axis, {"-", 0}), "must be one of x, y, z, -x, -y, -z");
}

TEST(ImportPlacement, EverySignedUpAxisTurnsToYUpByAProperRotation) {
  // A 1.7 m tall triangle along each file axis: its apex must end on top, and the turn must keep
  // handedness (a normal computed from the turned vertices equals the turned normal).
  const std::vector<std::pair<std::string, std::vector<float>>> axes = {
      {"x", {1, 0, 0}},   {"+x", {1, 0, 0}}, {"-x", {-1, 0, 0}}, {"y", {0, 1, 0}},
      {"-y", {0, -1, 0}}, {"z", {0, 0, 1}},  {"-z", {0, 0, -1}}};
  for (const auto& [up, dir] : axes) {
    const at::Tensor u = torch::tensor(dir);
    const at::Tensor side = at::roll(u, 1).abs();  // any axis other than up's
    Part p = named_part("body", "", "", 1);
    p.vertices = at::stack({side * 0.1f, side * -0.1f, u * 1.7f}).contiguous();
    const at::Tensor e1 = p.vertices[1] - p.vertices[0], e2 = p.vertices[2] - p.vertices[0];
    p.normals = at::linalg_cross(e1, e2).unsqueeze(0).expand({3, 3}).contiguous();
    SubjectMesh s = subject_of({p});
    const Placement pl = place_subject(s, {up, 1});
    const at::Tensor v = s.parts[0].vertices;
    EXPECT_NEAR(pl.height_m, 1.7, 1e-6) << up;
    EXPECT_EQ(v.select(1, 1).argmax().item<int64_t>(), 2) << up;
    EXPECT_NEAR(v[2][1].item<float>(), 1.7f, 1e-6) << up;
    const at::Tensor n = at::linalg_cross(v[1] - v[0], v[2] - v[0]);
    EXPECT_TRUE(at::allclose(n, s.parts[0].normals[0], 1e-5, 1e-6)) << up;
  }
}

TEST(ImportMesh, ObjTexturesKeepTheirOrientationAndAMissingTextureFallsBackToTheBaseColour) {
  test::TempDir dir("dama_import_obj");
  // A unit quad facing +z; the texture's top half red, bottom half blue.
  at::Tensor tex = torch::zeros({8, 8, 3});
  tex.slice(0, 0, 4).select(2, 0).fill_(1);
  tex.slice(0, 4, 8).select(2, 2).fill_(1);
  io::write_png(dir / "cloth.png", tex);
  std::ofstream(dir / "quad.mtl") << "newmtl Cloth\nKd 1 1 1\nmap_Kd cloth.png\n"
                                  << "newmtl Paint\nKd 0 1 0\nmap_Kd missing.png\n";
  std::ofstream(dir / "quad.obj")
      << "mtllib quad.mtl\no Shirt\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
      << "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl Cloth\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n"
      << "o Pants\nv -1 -1 -1\nv 1 -1 -1\nv 0 1 -1\nusemtl Paint\nf 5/1 6/2 7/3\n";
  const SubjectMesh s = read_subject_mesh(dir / "quad.obj");
  ASSERT_EQ(s.parts.size(), 2u);
  EXPECT_EQ(s.parts[0].texture, 0);
  EXPECT_EQ(s.parts[1].texture, -1);
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_NE(s.warnings[0].find("missing.png"), std::string::npos);
  EXPECT_TRUE(torch::allclose(s.parts[1].colors[0], torch::tensor({0.f, 1.f, 0.f})));

  const MergedMesh m = merge_parts(s);
  ASSERT_TRUE(m.texture.defined());
  render::MeshRenderInput in;
  in.vertices = m.vertices;
  in.faces = m.faces;
  in.vertex_colors = m.colors;
  in.face_uvs = m.face_uvs;
  in.texture = m.texture;
  const geometry::Camera cam = geometry::look_at({0, 0, 3}, {0, 0, 0}, {0, 1, 0}, 60, 64, 64);
  const render::MeshRenderResult r = render::render_mesh(in, cam);
  const at::Tensor top = r.rgb[20][32], bottom = r.rgb[44][32];
  EXPECT_GT(top[0].item<float>(), 0.9f);
  EXPECT_LT(top[2].item<float>(), 0.1f);
  EXPECT_GT(bottom[2].item<float>(), 0.9f);
  EXPECT_LT(bottom[0].item<float>(), 0.1f);

  EXPECT_DAMA_ERROR(read_subject_mesh(dir / "none.glb"), "file not found");
  test::write_bytes(dir / "broken.glb", "glTF but not really");
  EXPECT_DAMA_ERROR(read_subject_mesh(dir / "broken.glb"), "broken.glb");
  std::ofstream(dir / "empty.obj") << "# nothing\n";
  EXPECT_DAMA_ERROR(read_subject_mesh(dir / "empty.obj"), "empty.obj");
}

namespace {

const body::BodyModel& fit_body_model() {
  static const body::BodyModel model = [] {
    body::BuiltinOptions o;
    o.target_faces = 8000;
    return body::make_builtin_body(o);
  }();
  return model;
}

// Mean distance (mm) between the 22 body joints of two fits.
double joint_error_mm(const body::BodyParams& a, const body::BodyParams& b) {
  const at::Tensor ja = fit_body_model().pose(a).joints.slice(0, 0, 22);
  const at::Tensor jb = fit_body_model().pose(b).joints.slice(0, 0, 22);
  return (ja - jb).norm(2, 1).mean().item<double>() * 1000;
}

double psnr(const at::Tensor& a, const at::Tensor& b) {
  return -10 * std::log10((a - b).pow(2).mean().item<double>());
}

}  // namespace

// A T-posed body, turned and moved, in a shirt that stands 15 mm off its torso, written z-up in
// centimetres as separate "Skin" and "Shirt" meshes (no body under the shirt, as in a scan).
TEST(ImportBodyFit, FindsATPosedTurnedBodyInAZUpCentimetreFileFromNothing) {
  test::TempDir dir("dama_import_tpose");
  body::BodyParams truth;
  truth.betas = body::builtin_betas(1.80, 1.05);
  truth.global_orient = torch::tensor({0.f, 0.6f, 0.f});
  truth.transl = torch::tensor({0.3f, 0.1f, -0.2f});
  const body::PosedBody posed = fit_body_model().pose(truth);
  const at::Tensor faces = fit_body_model().faces();
  // Torso faces: dominated by the spine, pelvis and collar joints.
  const at::Tensor w = fit_body_model().skinning_weights();
  const at::Tensor dominant = std::get<1>(w.max(1));
  at::Tensor torso_vertex = torch::zeros({w.size(0)}, torch::kBool);
  for (int64_t j : {body::kPelvis, body::kSpine1, body::kSpine2, body::kSpine3, body::kLeftCollar,
                    body::kRightCollar}) {
    torso_vertex |= dominant == j;
  }
  const at::Tensor torso_face = torso_vertex.index_select(0, faces.view(-1)).view({-1, 3}).all(1);
  auto part = [&](const at::Tensor& keep, double lift, const std::string& name) {
    io::GlbPart p;
    p.name = name;
    p.material = name + "Material";
    p.vertices = (posed.vertices + lift * posed.normals).contiguous();
    p.faces = faces.index_select(0, keep.nonzero().view(-1));
    // z-up centimetres: file (x, y, z) = 100 · (X, −Z, Y).
    const at::Tensor v = p.vertices;
    p.vertices =
        (torch::stack({v.select(1, 0), -v.select(1, 2), v.select(1, 1)}, 1) * 100).contiguous();
    p.colors = torch::full_like(p.vertices, 0.6f);
    return p;
  };
  io::write_parts_glb(dir / "scan.glb",
                      {part(~torso_face, 0.0, "Skin"), part(torso_face, 0.015, "Shirt")});
  SubjectMesh s = read_subject_mesh(dir / "scan.glb");
  const Labelling l = label_parts(s, {});
  EXPECT_EQ(l.decisions[1].label, kUpper);
  const Placement pl = place_subject(s, {"z", 0});
  EXPECT_DOUBLE_EQ(pl.scale, 0.01);
  const MergedMesh m = merge_parts(s);
  BodyFitOptions o;
  const BodyFitReport fit = fit_body(fit_body_model(), m.vertices, m.faces, l.face_labels, o);
  EXPECT_NE(fit.start.find("T-pose"), std::string::npos) << fit.start;
  body::BodyParams moved = truth;
  moved.transl = truth.transl + pl.translation.to(at::kFloat);
  const double error = joint_error_mm(fit.params, moved);
  std::printf(
      "T-pose fit: %s, joint error %.2f mm, skin %.2f mm mean / %.2f mm p95, %.2f %% "
      "outside the clothing, %.1f s\n",
      fit.start.c_str(), error, fit.skin_mean_mm, fit.skin_p95_mm, fit.outside_percent,
      fit.seconds);
  EXPECT_LT(error, 15.0) << fit.start;
  EXPECT_LT(fit.skin_mean_mm, 5.0);
  EXPECT_LT(fit.outside_percent, 5.0);
  EXPECT_FALSE(fit.poor) << fit.verdict;
}

// dama synth's own subject (A-pose) exported as a GLB of named parts, imported from nothing:
// the same images and masks, and a body within 15 mm of the truth.
TEST(ImportRoundTrip, ASynthesisedSubjectImportsToItsOwnImagesMasksAndBody) {
  test::TempDir dir("dama_import_round_trip");
  synth::SynthOptions s;
  s.subject = 1;
  s.resolution = 96;
  s.rig.train_views = 4;
  s.rig.test_views = 2;
  s.samples = 2000;
  s.body_faces = 12000;
  s.fit_noise = {0, 0, 0};
  s.export_glb = true;
  synth::synthesize(s, dir / "synth");
  ImportOptions i;
  i.mesh = dir / "synth" / "subject.glb";
  i.resolution = s.resolution;
  i.rig = s.rig;
  i.samples = s.samples;
  i.body_faces = s.body_faces;
  const ImportReport r = import_subject(i, dir / "imported");
  EXPECT_FALSE(r.fit.poor) << r.fit.verdict;

  const io::Dataset a = io::read_dataset(dir / "synth"), b = io::read_dataset(dir / "imported");
  ASSERT_EQ(a.views.size(), b.views.size());
  double worst_psnr = INFINITY, worst_mask = 1;
  for (int v = 0; v < static_cast<int>(a.views.size()); ++v) {
    const double p = psnr(a.load_image(v), b.load_image(v));
    const double same = (a.load_mask(v) == b.load_mask(v)).to(at::kFloat).mean().item<double>();
    EXPECT_GE(p, 35.0) << v;
    EXPECT_GE(same, 0.99) << v;
    worst_psnr = std::min(worst_psnr, p);
    worst_mask = std::min(worst_mask, same);
  }
  body::BodyParams truth = body::read_body_params_npz(dir / "synth" / "gt" / "body.npz");
  truth.transl = truth.transl + r.placement.translation.to(at::kFloat);
  const double error = joint_error_mm(r.fit.params, truth);
  EXPECT_LT(error, 15.0) << r.fit.start;

  for (const char* f : {"fit.json", "fit.png", "import.json", "body.npz", "gt/face_labels.npy",
                        "gt/samples_full.ply", "gt/skin.ply", "gt/upper.ply", "gt/lower.ply"}) {
    EXPECT_TRUE(fs::exists(dir / "imported" / f)) << f;
  }
  // The outermost label over each body face agrees with the synthesised truth on most faces.
  const at::Tensor la = io::read_npy(dir / "synth" / "gt" / "face_labels.npy").to(at::kLong);
  const at::Tensor lb = io::read_npy(dir / "imported" / "gt" / "face_labels.npy").to(at::kLong);
  ASSERT_EQ(la.sizes(), lb.sizes());
  const double agree = (la == lb).to(at::kFloat).mean().item<double>();
  EXPECT_GE(agree, 0.9);
  std::printf(
      "round trip: images %.2f dB PSNR or more, masks %.4f equal or more, joint error "
      "%.2f mm (%s), skin %.2f mm mean / %.2f mm p95, body face labels %.4f equal\n",
      worst_psnr, worst_mask, error, r.fit.start.c_str(), r.fit.skin_mean_mm, r.fit.skin_p95_mm,
      agree);
}
