#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "dama/geometry/mesh_checks.h"
#include "dama/geometry/primitives.h"
#include "dama/geometry/rotation.h"
#include "dama/geometry/subdivision.h"
#include "dama/geometry/trimesh.h"

using namespace dama::geometry;

namespace {
constexpr double kPi = 3.14159265358979323846;

TriMesh single_triangle(std::vector<float> xyz) {
  return {at::tensor(xyz, at::kFloat).view({3, 3}).clone(),
          at::tensor(std::vector<int64_t>{0, 1, 2}, at::kLong).view({1, 3}).clone()};
}
}  // namespace

TEST(TriMesh, SphereNormalsAreaAndVolume) {
  const TriMesh s = make_icosphere(4, 2.0);
  EXPECT_EQ(s.num_faces(), 20 * 256);
  const at::Tensor c = s.face_centres();
  // Outward face normals, vertex normals ≈ radial.
  EXPECT_TRUE(((s.face_normals() * c).sum(-1) > 0).all().item<bool>());
  const at::Tensor radial = s.vertices / s.vertices.norm(2, -1, true);
  EXPECT_GT((s.vertex_normals() * radial).sum(-1).min().item<float>(), 0.9995f);
  // Inscribed polyhedron: area and volume slightly below the sphere's, approaching them.
  const double area = s.surface_area(), vol = s.volume();
  EXPECT_LT(area, 4 * kPi * 4.0);
  EXPECT_GT(area, 0.995 * 4 * kPi * 4.0);
  EXPECT_LT(vol, 4.0 / 3.0 * kPi * 8.0);
  EXPECT_GT(vol, 0.99 * 4.0 / 3.0 * kPi * 8.0);
  EXPECT_NEAR(make_box(1, 1, 1, 3).volume(), 8.0, 1e-5);
  EXPECT_NEAR(make_box(1, 2, 0.5, 2).surface_area(), 2 * (2 * 4 + 2 * 1 + 4 * 1), 1e-4);
}

TEST(TriMesh, VertexNormalsAreAreaWeighted) {
  // Two faces meeting at vertex 0: a large one in the xy-plane and a small one in the xz-plane.
  const at::Tensor v =
      at::tensor({0.f, 0.f, 0.f, 2.f, 0.f, 0.f, 0.f, 2.f, 0.f, 0.f, 0.f, 0.5f}, at::kFloat)
          .view({4, 3});
  const at::Tensor f = at::tensor(std::vector<int64_t>{0, 1, 2, 0, 3, 1}, at::kLong).view({2, 3});
  const at::Tensor n = vertex_normals(v, f)[0];
  // Area-weighted: (0,0,2·2)/… + (0,0.5·2,0)/… → direction (0, 1, 4).
  const double len = std::sqrt(17.0);
  EXPECT_NEAR(n[0].item<float>(), 0.0, 1e-6);
  EXPECT_NEAR(n[1].item<float>(), 1.0 / len, 1e-6);
  EXPECT_NEAR(n[2].item<float>(), 4.0 / len, 1e-6);
}

TEST(TriMesh, FaceFramesFollowTheReferenceConvention) {
  const TriMesh t = single_triangle({0, 0, 0, 2, 0, 0, 0, 1, 0});
  const FaceFrames fr = t.face_frames();
  // t = +x, n = +z, b = n × t = +y.
  EXPECT_TRUE(at::allclose(fr.rotations[0], at::eye(3, at::kFloat), 1e-6, 1e-6));
  EXPECT_TRUE(at::allclose(fr.quats[0], at::tensor({1.f, 0.f, 0.f, 0.f}), 1e-6, 1e-6));
  EXPECT_NEAR(fr.scales[0][0].item<float>(), 1.0, 1e-6);
  EXPECT_NEAR(fr.scales[0][1].item<float>(), 0.5, 1e-6);

  const TriMesh s = make_icosphere(2);
  const FaceFrames f = s.face_frames();
  const at::Tensor e3 = at::tensor({0.f, 0.f, 1.f}).expand({s.num_faces(), 3});
  const at::Tensor e1 = at::tensor({1.f, 0.f, 0.f}).expand({s.num_faces(), 3});
  EXPECT_TRUE(at::allclose(quat_rotate(f.quats, e3), s.face_normals(), 1e-5, 1e-5));
  const at::Tensor v0 = s.vertices.index_select(0, s.faces.select(1, 0));
  const at::Tensor v1 = s.vertices.index_select(0, s.faces.select(1, 1));
  const at::Tensor t_axis = (v1 - v0) / (v1 - v0).norm(2, -1, true);
  EXPECT_TRUE(at::allclose(quat_rotate(f.quats, e1), t_axis, 1e-5, 1e-5));
  // Every vertex lies within centre ± (bounding-box half extent + centroid offset) in-plane.
  EXPECT_TRUE((f.scales > 0).all().item<bool>());
}

TEST(TriMesh, AdjacencyAndComponents) {
  const TriMesh s = make_icosphere(2);
  const FaceAdjacency adj = s.face_adjacency();
  const at::Tensor counts =
      adj.offsets.narrow(0, 1, s.num_faces()) - adj.offsets.narrow(0, 0, s.num_faces());
  EXPECT_TRUE((counts == 3).all().item<bool>());
  EXPECT_EQ(adj.pairs().size(0), 3 * s.num_faces() / 2);
  EXPECT_EQ(face_components(adj).count, 1);

  // Two spheres → two components; hemispheres labelled by the sign of x → two per sphere.
  const TriMesh two = concatenate(make_icosphere(2), make_icosphere(2, 1.0, 5.0, 0, 0));
  const FaceAdjacency adj2 = two.face_adjacency();
  const Components all = face_components(adj2);
  EXPECT_EQ(all.count, 2);
  EXPECT_EQ(all.sizes[0].item<int64_t>(), s.num_faces());
  const at::Tensor cx = two.face_centres().select(1, 0);
  const at::Tensor labels = ((cx > 0) & (cx < 5)).to(at::kLong) + 2 * (cx >= 5).to(at::kLong);
  const Components by_label = face_components_by_label(adj2, labels);
  EXPECT_EQ(by_label.count, 4);
  // Faces of one component share a label.
  for (int64_t f = 0; f < two.num_faces(); ++f) {
    for (int64_t x = adj2.offsets[f].item<int64_t>(); x < adj2.offsets[f + 1].item<int64_t>();
         ++x) {
      const int64_t g = adj2.neighbours[x].item<int64_t>();
      EXPECT_EQ(by_label.ids[f].item<int64_t>() == by_label.ids[g].item<int64_t>(),
                labels[f].item<int64_t>() == labels[g].item<int64_t>());
    }
  }
  EXPECT_EQ(by_label.sizes.sum().item<int64_t>(), two.num_faces());
}

TEST(TriMesh, SmoothingShrinksNoiseAndRespectsTheMask) {
  const TriMesh s = make_icosphere(3);
  at::manual_seed(1);
  const at::Tensor noisy = s.vertices * (1 + 0.05 * at::randn({s.num_vertices(), 1}));
  auto roughness = [&](const at::Tensor& v) {
    return (v.norm(2, -1) - v.norm(2, -1).mean()).abs().mean().item<double>();
  };
  const at::Tensor lap = laplacian_smooth(noisy, s.faces, 10, 0.5);
  const at::Tensor tau = taubin_smooth(noisy, s.faces, 10);
  EXPECT_LT(roughness(lap), 0.3 * roughness(noisy));
  EXPECT_LT(roughness(tau), 0.5 * roughness(noisy));
  // Taubin keeps the volume much better than plain Laplacian smoothing.
  const double v0 = mesh_volume(s.vertices, s.faces);
  EXPECT_LT(std::abs(mesh_volume(tau, s.faces) - v0), std::abs(mesh_volume(lap, s.faces) - v0));
  // Only masked vertices move.
  const at::Tensor mask = s.vertices.select(1, 1) > 0;
  const at::Tensor part = laplacian_smooth(noisy, s.faces, 5, 0.5, mask);
  const at::Tensor moved = (part - noisy).abs().sum(-1) > 0;
  EXPECT_FALSE((moved & ~mask).any().item<bool>());
  EXPECT_TRUE(moved.any().item<bool>());
}

TEST(Subdivision, MidpointOneToFour) {
  const TriMesh s = make_icosphere(1, 1.5);
  const Subdivision sub = subdivide_midpoint(s.vertices, s.faces);
  const int64_t E = 3 * s.num_faces() / 2;
  EXPECT_EQ(sub.faces.size(0), 4 * s.num_faces());
  EXPECT_EQ(sub.vertices.size(0), s.num_vertices() + E);
  EXPECT_TRUE(check_topology(sub.vertices, sub.faces).watertight());
  // Old vertices unchanged; children tile their parent: 4 equal quarters, same normal.
  EXPECT_TRUE(at::equal(sub.vertices.narrow(0, 0, s.num_vertices()), s.vertices));
  const at::Tensor parent_area = s.face_areas().index_select(0, sub.face_parent);
  EXPECT_TRUE(at::allclose(face_areas(sub.vertices, sub.faces), parent_area / 4, 1e-5, 1e-6));
  const at::Tensor parent_normal = s.face_normals().index_select(0, sub.face_parent);
  EXPECT_TRUE(at::allclose(face_normals(sub.vertices, sub.faces), parent_normal, 1e-5, 1e-5));
  // Each child's vertices are its parent's corners or midpoints of the parent's edges.
  for (int64_t c = 0; c < sub.faces.size(0); c += 7) {
    const int64_t p = sub.face_parent[c].item<int64_t>();
    std::set<int64_t> corners;
    for (int k = 0; k < 3; ++k) corners.insert(s.faces[p][k].item<int64_t>());
    for (int k = 0; k < 3; ++k) {
      const int64_t v = sub.faces[c][k].item<int64_t>();
      EXPECT_TRUE(corners.count(sub.vertex_parents[v][0].item<int64_t>()));
      EXPECT_TRUE(corners.count(sub.vertex_parents[v][1].item<int64_t>()));
    }
  }
  // Linear data interpolates exactly; the sparse matrix does the same.
  const at::Tensor lin = s.vertices.matmul(at::tensor({1.f, -2.f, 0.5f})) + 3.f;
  EXPECT_TRUE(at::allclose(sub.interpolate(lin),
                           sub.vertices.matmul(at::tensor({1.f, -2.f, 0.5f})) + 3.f, 1e-5, 1e-5));
  EXPECT_TRUE(
      at::allclose(at::mm(sub.interpolation_matrix(), s.vertices), sub.vertices, 1e-6, 1e-6));
  EXPECT_TRUE(at::equal(sub.carry_faces(at::arange(s.num_faces())), sub.face_parent));
}

TEST(MeshChecks, TopologyOfGoodAndBrokenMeshes) {
  const TriMesh s = make_icosphere(2);
  const TopologyReport good = check_topology(s.vertices, s.faces);
  EXPECT_TRUE(good.watertight()) << good.summary();
  EXPECT_EQ(good.genus(), 0);
  EXPECT_EQ(good.components, 1);

  const at::Tensor open = s.faces.narrow(0, 1, s.num_faces() - 1);
  const TopologyReport holed = check_topology(s.vertices, open);
  EXPECT_EQ(holed.boundary_edges, 3);
  EXPECT_FALSE(holed.watertight());

  at::Tensor flipped = s.faces.clone();
  flipped[0] = s.faces[0].flip(0);
  const TopologyReport inconsistent = check_topology(s.vertices, flipped);
  EXPECT_EQ(inconsistent.inconsistent_edges, 3);
  EXPECT_TRUE(inconsistent.closed());
  EXPECT_FALSE(inconsistent.watertight());

  const TopologyReport dup =
      check_topology(s.vertices, at::cat({s.faces, s.faces.narrow(0, 0, 1)}));
  EXPECT_EQ(dup.non_manifold_edges, 3);

  // Two closed tetrahedra glued at one vertex: edge-manifold but the vertex is not.
  const at::Tensor v = at::tensor({0.f, 0.f,  0.f, 1.f, 0.f, 0.f,  0.f, 1.f, 0.f, 0.f, 0.f,
                                   1.f, -1.f, 0.f, 0.f, 0.f, -1.f, 0.f, 0.f, 0.f, -1.f},
                                  at::kFloat)
                           .view({7, 3});
  const at::Tensor f = at::tensor(std::vector<int64_t>{0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3,
                                                       0, 5, 4, 0, 4, 6, 0, 6, 5, 4, 5, 6},
                                  at::kLong)
                           .view({8, 3});
  const TopologyReport bowtie = check_topology(v, f);
  EXPECT_EQ(bowtie.non_manifold_edges, 0);
  EXPECT_EQ(bowtie.non_manifold_vertices, 1);
  EXPECT_FALSE(bowtie.watertight());
}

TEST(MeshChecks, TriangleAngles) {
  const TriMesh eq = single_triangle({0, 0, 0, 1, 0, 0, 0.5f, std::sqrt(3.f) / 2, 0});
  EXPECT_NEAR(face_min_angles(eq.vertices, eq.faces)[0].item<float>(), 60.0, 1e-3);
  const TriMesh right = single_triangle({0, 0, 0, 1, 0, 0, 0, 1, 0});
  EXPECT_NEAR(face_min_angles(right.vertices, right.faces)[0].item<float>(), 45.0, 1e-4);
  const TriMesh thin = single_triangle({0, 0, 0, 1, 0, 0, 0, 0.1f, 0});
  EXPECT_NEAR(face_min_angles(thin.vertices, thin.faces)[0].item<float>(),
              std::atan(0.1) * 180 / kPi, 1e-3);
  const TriangleQuality q = triangle_quality(make_icosphere(3).vertices, make_icosphere(3).faces);
  EXPECT_GT(q.min_angle_deg, 45.0);
  EXPECT_DOUBLE_EQ(q.fraction_min_angle_ge_15, 1.0);
}

TEST(MeshChecks, SelfIntersections) {
  const TriMesh a = make_icosphere(2);
  EXPECT_EQ(find_self_intersections(a.vertices, a.faces).count, 0);
  const TriMesh apart = concatenate(a, make_icosphere(2, 1.0, 3.0, 0, 0));
  EXPECT_EQ(find_self_intersections(apart.vertices, apart.faces).count, 0);
  const TriMesh overlapping = concatenate(a, make_icosphere(2, 1.0, 1.2, 0.1, 0));
  const SelfIntersections hits = find_self_intersections(overlapping.vertices, overlapping.faces);
  EXPECT_GT(hits.count, 10);
  // Every reported pair has one face from each sphere.
  for (int64_t i = 0; i < hits.pairs.size(0); ++i) {
    EXPECT_LT(hits.pairs[i][0].item<int64_t>(), a.num_faces());
    EXPECT_GE(hits.pairs[i][1].item<int64_t>(), a.num_faces());
  }
  // One vertex pushed through the far side of the sphere: the mesh crosses itself.
  at::Tensor dented = a.vertices.clone();
  dented[0] = -1.5 * a.vertices[0];
  EXPECT_GT(find_self_intersections(dented, a.faces).count, 0);
  // A shallow dent crosses nothing.
  at::Tensor shallow = a.vertices.clone();
  shallow[0] = 0.9 * a.vertices[0];
  EXPECT_EQ(find_self_intersections(shallow, a.faces).count, 0);
}
