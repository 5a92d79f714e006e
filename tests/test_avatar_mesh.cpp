// Garment meshes from a layered avatar: extraction (vertex means), the non-intersection guarantee
// against the body and the layer below, the skinned GLB writer (file layout and assimp
// round trip) and bad input.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstring>

#include "dama/avatar/garment_mesh.h"
#include "dama/body/builtin.h"
#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/labels.h"
#include "dama/geometry/mesh_checks.h"
#include "dama/geometry/mesh_crossings.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/rotation.h"
#include "dama/io/gltf.h"
#include "dama/io/mesh_import.h"
#include "support/test_support.h"

using namespace dama;
using avatar::GarmentMesh;

namespace {

// A small built-in body, one subdivision level, in a mild pose, with a lower layer (thighs to
// just above the hips) under an upper layer (hips to shoulders, the torso only), 8 Gaussians a
// face at random offsets, restacked.
struct Scene {
  model::BodyRig rig;
  body::BodyParams params;
  model::PosedRig posed;
  avatar::LayeredAvatar avatar;
};

body::BodyParams mild_pose() {
  body::BodyParams p;
  auto set = [&](int joint, int axis, float angle) { p.body_pose[3 * (joint - 1) + axis] = angle; };
  set(4, 0, 0.4f);    // left knee
  set(5, 0, 0.2f);    // right knee
  set(16, 2, -0.4f);  // left shoulder down
  set(17, 2, 0.3f);   // right shoulder down
  set(18, 1, -0.5f);  // left elbow
  set(3, 0, 0.15f);   // spine1
  return p;
}

at::Tensor faces_where(const at::Tensor& centres, double y_lo, double y_hi, double half_width) {
  const at::Tensor x = centres.select(1, 0), y = centres.select(1, 1);
  return ((y > y_lo) & (y < y_hi) & (x.abs() < half_width)).nonzero().reshape({-1});
}

model::AnchoredGaussians layer_on(const at::Tensor& faces, const model::PosedRig& posed,
                                  std::uint64_t seed) {
  model::InitOptions o;
  o.copies_per_face = 8;
  model::AnchoredGaussians g =
      model::init_on_faces(faces, posed.surface, posed.face_half_extents, o);
  torch::manual_seed(seed);
  g.offset_raw = at::rand({g.size()}) * 2 - 7;  // softplus: about 1 to 7 mm above δ_min
  g.bary_logits = g.bary_logits + 0.3 * at::randn_like(g.bary_logits);
  g.features = at::rand({g.size(), 3});
  return g;
}

Scene make_scene() {
  body::BuiltinOptions bo;
  bo.target_faces = 5000;
  Scene s{model::make_body_rig(body::make_builtin_body(bo), 1), mild_pose(), {}, {}};
  s.posed = model::pose_rig(s.rig, s.params);
  const at::Tensor rest = s.rig.fine.rest_joints(s.params);
  const double pelvis = rest[0][1].item<double>(), hip = rest[1][1].item<double>();
  const double knee = rest[4][1].item<double>(), shoulder = rest[16][1].item<double>();
  const double width = rest[16][0].abs().item<double>();
  const at::Tensor centres =
      geometry::face_centres(s.rig.fine.template_vertices(), s.rig.fine.faces());
  s.avatar.body.model = "builtin";
  s.avatar.body.builtin_faces = 5000;
  s.avatar.body.subdivide = 1;
  s.avatar.body.params = s.params;
  s.avatar.layers.push_back(
      {"lower", kLower, layer_on(faces_where(centres, knee, pelvis + 0.08, width), s.posed, 1)});
  s.avatar.layers.push_back(
      {"upper", kUpper, layer_on(faces_where(centres, hip, shoulder - 0.03, width), s.posed, 2)});
  avatar::restack(s.avatar, s.posed.surface);
  return s;
}

const Scene& scene() {
  static const Scene s = make_scene();
  return s;
}

const std::vector<GarmentMesh>& posed_meshes() {
  static const std::vector<GarmentMesh> m = avatar::extract_garment_meshes(
      scene().avatar, {0, 1}, scene().posed, scene().rig, avatar::GarmentMeshOptions{});
  return m;
}

at::Tensor body_signed_distance(const at::Tensor& points) {
  const geometry::MeshDistance d(scene().posed.coarse_vertices, scene().rig.coarse.faces());
  return d.signed_distance(points);
}

std::int64_t body_crossings(const GarmentMesh& m) {
  return geometry::find_crossings(m.vertices, m.faces, scene().posed.coarse_vertices,
                                  scene().rig.coarse.faces())
      .count;
}

}  // namespace

TEST(GarmentMesh, ExtractionStaysOutsideTheBody) {
  const double clearance = avatar::GarmentMeshOptions{}.min_clearance;
  for (const GarmentMesh& m : posed_meshes()) {
    SCOPED_TRACE(m.name);
    EXPECT_GT(m.faces.size(0), 1000);
    const at::Tensor sd = body_signed_distance(m.vertices);
    EXPECT_GE(sd.min().item<double>(), clearance - 1e-6);  // exact signed distance
    EXPECT_EQ(body_crossings(m), 0);                       // triangle–triangle
    EXPECT_TRUE(m.body.ok());
    EXPECT_NEAR(m.body.min_distance, sd.min().item<double>(), 1e-6);
    EXPECT_TRUE(m.ok());
    EXPECT_GE(m.colors.min().item<float>(), 0.f);
    EXPECT_LE(m.colors.max().item<float>(), 1.f);
  }
}

TEST(GarmentMesh, UpperMeshStaysOutsideTheLowerMesh) {
  const GarmentMesh& lower = posed_meshes()[0];
  const GarmentMesh& upper = posed_meshes()[1];
  ASSERT_EQ(lower.name, "lower");
  ASSERT_EQ(upper.lower.size(), 1u);
  EXPECT_EQ(upper.lower[0].name, "lower");
  EXPECT_TRUE(upper.lower[0].ok());
  EXPECT_EQ(
      geometry::find_crossings(upper.vertices, upper.faces, lower.vertices, lower.faces).count, 0);
  // The layers overlap, so the check is not vacuous: some upper vertices lie over the lower mesh.
  const at::Tensor shared = at::isin(upper.body_vertex, lower.body_vertex);
  EXPECT_GT(shared.sum().item<std::int64_t>(), 100);
  const geometry::TriMesh shell = avatar::garment_shell(lower, scene().posed.surface);
  const geometry::TopologyReport topo = geometry::check_topology(shell.vertices, shell.faces);
  EXPECT_TRUE(topo.closed() && topo.oriented()) << topo.summary();
  const at::Tensor sd =
      geometry::MeshDistance(shell.vertices, shell.faces).signed_distance(upper.vertices);
  EXPECT_GE(sd.min().item<double>(), avatar::GarmentMeshOptions{}.min_clearance - 1e-6);
}

TEST(GarmentMesh, ShellStaysOutsideInWhenTheMeshDipsIntoTheBody) {
  avatar::GarmentMeshOptions o;
  o.inflation = -0.004;
  const auto& s = scene();
  const GarmentMesh lower =
      avatar::garment_surface(s.avatar.layers[0].gaussians, s.posed.surface, o);
  ASSERT_LT(body_signed_distance(lower.vertices).min().item<double>(), 0);
  const geometry::TriMesh shell = avatar::garment_shell(lower, s.posed.surface);
  const geometry::MeshDistance d(shell.vertices, shell.faces);
  const at::Tensor n = s.posed.surface.vertex_normals.index_select(0, lower.body_vertex);
  // 5 cm out along the body normal is outside (or, between the thighs, at most inside the thin
  // shell of the other leg); the shell's inside lies just under the mesh.
  const at::Tensor out = d.signed_distance(lower.vertices + 0.05 * n);
  EXPECT_GT(out.min().item<double>(), -0.005);
  EXPECT_GT((out > 0).to(at::kFloat).mean().item<double>(), 0.95);
  const at::Tensor under = lower.vertices - 0.5 * avatar::kShellDepth * n;
  EXPECT_LT(at::median(d.signed_distance(under)).item<double>(), 0);
}

TEST(GarmentMesh, RepairPushesADeflatedMeshOutOfTheBody) {
  avatar::GarmentMeshOptions o;
  o.inflation = -0.008;  // 8 mm inwards: most vertices start inside the body
  const auto& s = scene();
  const GarmentMesh raw = avatar::garment_surface(s.avatar.layers[1].gaussians, s.posed.surface, o);
  ASSERT_LT(body_signed_distance(raw.vertices).min().item<double>(), 0);
  o.repair_rounds = 12;
  const GarmentMesh m = avatar::extract_garment_mesh(s.avatar, 1, s.posed, s.rig, o);
  EXPECT_GT(m.moved_vertices, 0);
  EXPECT_GE(body_signed_distance(m.vertices).min().item<double>(), o.min_clearance - 1e-6);
  EXPECT_EQ(body_crossings(m), 0);
  EXPECT_TRUE(m.body.ok());

  o.repair_rounds = 0;  // check only: the failure is reported, not hidden
  const GarmentMesh unrepaired = avatar::extract_garment_mesh(s.avatar, 1, s.posed, s.rig, o);
  EXPECT_GT(unrepaired.body.inside, 0);
  EXPECT_FALSE(unrepaired.ok());
  EXPECT_EQ(unrepaired.moved_vertices, 0);
}

TEST(GarmentMesh, VerticesAreMeansOfGaussianMeansOnIncidentFaces) {
  avatar::GarmentMeshOptions o;
  o.smoothing_iterations = 0;
  o.inflation = 0;
  const auto& s = scene();
  const model::AnchoredGaussians& g = s.avatar.layers[1].gaussians;
  const GarmentMesh m = avatar::garment_surface(g, s.posed.surface, o);
  const at::Tensor means = model::means(g, s.posed.surface).contiguous();
  const at::Tensor face_id = g.face_id.contiguous();
  const at::Tensor faces = s.posed.surface.faces.contiguous();
  const float* mu = means.data_ptr<float>();
  const float* col = g.features.contiguous().data_ptr<float>();
  const std::int64_t* fid = face_id.data_ptr<std::int64_t>();
  const std::int64_t* fv = faces.data_ptr<std::int64_t>();
  // Sample vertices; for each, a slow pass over all Gaussians.
  for (std::int64_t i = 0; i < m.vertices.size(0); i += 37) {
    const std::int64_t v = m.body_vertex[i].item<std::int64_t>();
    double sum[3] = {0, 0, 0}, csum[3] = {0, 0, 0};
    int n = 0;
    for (std::int64_t k = 0; k < g.size(); ++k) {
      const std::int64_t* f = fv + 3 * fid[k];
      if (f[0] != v && f[1] != v && f[2] != v) continue;
      for (int c = 0; c < 3; ++c) sum[c] += mu[3 * k + c], csum[c] += col[3 * k + c];
      ++n;
    }
    ASSERT_GT(n, 0);
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(m.vertices[i][c].item<double>(), sum[c] / n, 1e-5);
      EXPECT_NEAR(m.colors[i][c].item<double>(), csum[c] / n, 1e-5);
    }
  }
  // Faces: the unique faces with Gaussians, in the body's connectivity.
  const at::Tensor unique_faces = std::get<0>(at::_unique(g.face_id));
  EXPECT_TRUE(m.body_face.equal(unique_faces));
  EXPECT_TRUE(m.body_vertex.index_select(0, m.faces.reshape({-1}))
                  .equal(faces.index_select(0, m.body_face).reshape({-1})));
}

TEST(GarmentMesh, SkinnedGlbRoundTripsThroughAssimp) {
  const auto& s = scene();
  const model::PosedRig bind = model::pose_rig(s.rig, body::canonical_params(s.params));
  const std::vector<GarmentMesh> meshes =
      avatar::extract_garment_meshes(s.avatar, {0, 1}, bind, s.rig, avatar::GarmentMeshOptions{});
  const GarmentMesh& m = meshes[1];
  EXPECT_TRUE(m.ok());
  test::TempDir dir;
  const auto path = dir / "upper.glb";
  io::write_glb(path, avatar::skinned_garment(m, s.rig, bind));

  const io::ImportedScene imported = io::import_scene(path);
  ASSERT_EQ(imported.meshes.size(), 1u);
  const io::ImportedMesh& im = imported.meshes[0];
  EXPECT_EQ(im.num_vertices, m.vertices.size(0));
  EXPECT_EQ(im.num_faces, m.faces.size(0));
  EXPECT_TRUE(im.has_normals);
  EXPECT_TRUE(im.has_colors);
  EXPECT_EQ(static_cast<std::int64_t>(im.bone_names.size()), s.rig.fine.num_joints());
  EXPECT_LE((im.bone_weight_sums - 1).abs().max().item<double>(), 1e-4);
  // The mesh sits at the bind pose, triangle by triangle (an importer may renumber the vertices:
  // assimp 6 numbers a glTF mesh's vertices in the order its faces first use them).
  EXPECT_TRUE(at::allclose(im.vertices.index_select(0, im.faces.reshape({-1})),
                           m.vertices.index_select(0, m.faces.reshape({-1})), 0, 1e-6));
}

TEST(GarmentMesh, SkinnedBindMeshFollowsTheBodyIntoThePose) {
  // glTF skinning, v' = Σ_k w_k G_k(pose) G_k(bind)⁻¹ v, of the bind-pose mesh lands on the mesh
  // extracted in the pose itself (up to smoothing, repair and the four-weight limit).
  const auto& s = scene();
  const model::PosedRig bind = model::pose_rig(s.rig, body::canonical_params(s.params));
  const GarmentMesh m =
      avatar::extract_garment_mesh(s.avatar, 1, bind, s.rig, avatar::GarmentMeshOptions{});
  const io::SkinnedMesh skinned = avatar::skinned_garment(m, s.rig, bind);
  const GarmentMesh& posed = posed_meshes()[1];
  ASSERT_TRUE(posed.body_vertex.equal(m.body_vertex));
  const at::Tensor a =
      at::matmul(s.posed.joint_transforms, at::linalg_inv(skinned.bind_transforms));
  const std::int64_t v = m.vertices.size(0);
  const at::Tensor blend = (a.index_select(0, skinned.joints.reshape({-1})).view({v, 4, 4, 4}) *
                            skinned.weights.view({v, 4, 1, 1}))
                               .sum(1);
  const at::Tensor moved =
      at::matmul(blend.slice(1, 0, 3).slice(2, 0, 3), m.vertices.unsqueeze(2)).squeeze(2) +
      blend.slice(1, 0, 3).select(2, 3);
  const at::Tensor error = (moved - posed.vertices).norm(2, 1);
  EXPECT_LT(at::median(error).item<double>(), 0.001);
  EXPECT_LT(error.max().item<double>(), 0.01);
}

TEST(GarmentMesh, GlbLayoutFollowsTheSpec) {
  const auto& s = scene();
  const model::PosedRig bind = model::pose_rig(s.rig, body::canonical_params(s.params));
  const GarmentMesh m =
      avatar::extract_garment_mesh(s.avatar, 0, bind, s.rig, avatar::GarmentMeshOptions{});
  test::TempDir dir;
  io::write_glb(dir / "lower.glb", avatar::skinned_garment(m, s.rig, bind));
  const std::string bytes = read_file(dir / "lower.glb");
  auto u32 = [&](std::size_t at) {
    std::uint32_t v;
    std::memcpy(&v, bytes.data() + at, 4);
    return v;
  };
  ASSERT_GE(bytes.size(), 28u);
  EXPECT_EQ(bytes.substr(0, 4), "glTF");
  EXPECT_EQ(u32(4), 2u);
  EXPECT_EQ(u32(8), bytes.size());
  const std::uint32_t json_length = u32(12);
  EXPECT_EQ(json_length % 4, 0u);
  EXPECT_EQ(bytes.substr(16, 4), "JSON");
  const std::size_t bin_at = 20 + json_length;
  const std::uint32_t bin_length = u32(bin_at);
  EXPECT_EQ(bin_length % 4, 0u);
  EXPECT_EQ(bytes.substr(bin_at + 4, 4), std::string("BIN\0", 4));
  EXPECT_EQ(bin_at + 8 + bin_length, bytes.size());

  const Json j = Json::parse(bytes.substr(20, json_length));
  EXPECT_EQ(j["asset"]["version"], "2.0");
  EXPECT_LE(j["buffers"][0]["byteLength"].get<std::uint32_t>(), bin_length);
  for (const auto& view : j["bufferViews"]) EXPECT_EQ(view["byteOffset"].get<int>() % 4, 0);
  const Json& attributes = j["meshes"][0]["primitives"][0]["attributes"];
  const Json& position = j["accessors"][attributes["POSITION"].get<int>()];
  ASSERT_TRUE(position.contains("min") && position.contains("max"));
  EXPECT_NEAR(position["min"][1].get<double>(), m.vertices.select(1, 1).min().item<double>(), 0);
  EXPECT_EQ(j["accessors"][attributes["JOINTS_0"].get<int>()]["componentType"], 5123);
  const Json& skin = j["skins"][0];
  ASSERT_EQ(skin["joints"].size(), static_cast<std::size_t>(s.rig.fine.num_joints()));
  for (std::size_t k = 0; k < skin["joints"].size(); ++k) {
    EXPECT_EQ(j["nodes"][skin["joints"][k].get<int>()]["name"], s.rig.fine.joint_names()[k]);
  }

  // Each joint's bind-pose world transform (nodes composed down the tree) times its inverse
  // bind matrix is the identity, so the mesh sits still until a joint moves.
  const int ibm_view = j["accessors"][skin["inverseBindMatrices"].get<int>()]["bufferView"];
  const std::size_t ibm_at = bin_at + 8 + j["bufferViews"][ibm_view]["byteOffset"].get<int>();
  const auto& parents = s.rig.fine.parents();
  std::vector<at::Tensor> world(parents.size());
  for (std::size_t k = 0; k < parents.size(); ++k) {
    const Json& node = j["nodes"][k];
    at::Tensor local = at::eye(4, at::kDouble);
    for (int c = 0; c < 3; ++c) local[c][3] = node["translation"][c].get<double>();
    if (node.contains("rotation")) {
      const Json& q = node["rotation"];  // x, y, z, w
      const at::Tensor wxyz = at::tensor(
          {q[3].get<double>(), q[0].get<double>(), q[1].get<double>(), q[2].get<double>()});
      local.slice(0, 0, 3).slice(1, 0, 3).copy_(geometry::quat_to_matrix(wxyz));
    }
    world[k] = parents[k] < 0 ? local : at::matmul(world[parents[k]], local);
    at::Tensor ibm = at::empty({16}, at::kFloat);
    std::memcpy(ibm.data_ptr<float>(), bytes.data() + ibm_at + 64 * k, 64);
    const at::Tensor product = at::matmul(world[k], ibm.view({4, 4}).t().to(at::kDouble));
    EXPECT_TRUE(at::allclose(product, at::eye(4, at::kDouble), 0, 1e-5)) << "joint " << k;
  }
}

TEST(GarmentMesh, SkinWeightsKeepTheFourLargest) {
  const at::Tensor w = at::tensor({0.05f, 0.4f, 0.1f, 0.3f, 0.1f, 0.05f, 0.f}).view({1, 7});
  const io::SkinWeights top = io::limit_skin_weights(w, 4);
  EXPECT_TRUE(top.joints.equal(at::tensor({1, 3, 2, 4}, at::kLong).view({1, 4})) ||
              top.joints.equal(at::tensor({1, 3, 4, 2}, at::kLong).view({1, 4})));
  EXPECT_NEAR(top.weights.sum().item<double>(), 1.0, 1e-6);
  EXPECT_NEAR(top.weights[0][0].item<double>(), 0.4 / 0.9, 1e-6);
  const io::SkinWeights few = io::limit_skin_weights(at::tensor({0.f, 1.f}).view({1, 2}), 4);
  EXPECT_TRUE(few.joints.equal(at::tensor({1, 0, 0, 0}, at::kLong).view({1, 4})));
}

TEST(GarmentMesh, CrossingsBetweenTwoMeshes) {
  const at::Tensor a = at::tensor({0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}).view({3, 3});
  const at::Tensor b_cross =
      at::tensor({0.2f, 0.2f, -0.5f, 0.2f, 0.2f, 0.5f, 0.3f, 0.6f, 0.f}).view({3, 3});
  const at::Tensor f = at::tensor({0, 1, 2}, at::kLong).view({1, 3});
  const geometry::Crossings x = geometry::find_crossings(a, f, b_cross, f);
  EXPECT_EQ(x.count, 1);
  EXPECT_TRUE(x.pairs.equal(at::tensor({0, 0}, at::kLong).view({1, 2})));
  EXPECT_EQ(geometry::find_crossings(a, f, b_cross + 2, f).count, 0);
}

TEST(GarmentMesh, BadInputIsNamed) {
  const auto& s = scene();
  EXPECT_DAMA_ERROR(avatar::garment_layer_indices(s.avatar, {"upper", "coat"}), "'coat'");
  EXPECT_EQ(avatar::garment_layer_indices(s.avatar, {}), (std::vector<int>{0, 1}));
  EXPECT_DAMA_ERROR(avatar::extract_garment_mesh(s.avatar, 2, s.posed, s.rig, {}), "out of range");
  EXPECT_DAMA_ERROR(avatar::extract_garment_mesh(s.avatar, -1, s.posed, s.rig, {}), "layer index");
  avatar::LayeredAvatar empty = s.avatar;
  empty.layers[0].gaussians = model::AnchoredGaussians{};
  EXPECT_DAMA_ERROR(avatar::extract_garment_mesh(empty, 0, s.posed, s.rig, {}), "no Gaussians");

  test::TempDir dir;
  test::write_bytes(dir / "file", "not a folder");
  const io::SkinnedMesh skinned = avatar::skinned_garment(posed_meshes()[0], s.rig, s.posed);
  EXPECT_DAMA_ERROR(io::write_glb(dir / "file" / "x.glb", skinned), (dir / "file").string());
  io::SkinnedMesh bad = skinned;
  bad.weights = bad.weights * 2;
  EXPECT_DAMA_ERROR(io::write_glb(dir / "bad.glb", bad), "weights");
  EXPECT_FALSE(std::filesystem::exists(dir / "bad.glb"));

  EXPECT_DAMA_ERROR(io::import_scene(dir / "missing.glb"), "missing.glb");
  test::write_bytes(dir / "junk.glb", "glTF this is not a real file");
  EXPECT_DAMA_ERROR(io::import_scene(dir / "junk.glb"), "junk.glb");
}
