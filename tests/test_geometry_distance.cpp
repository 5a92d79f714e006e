#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>

#include "dama/geometry/bvh.h"
#include "dama/geometry/knn.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/primitives.h"

using namespace dama::geometry;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Exact signed distance to the box [-h, h]^3.
double box_sdf(double x, double y, double z, double h) {
  const double qx = std::abs(x) - h, qy = std::abs(y) - h, qz = std::abs(z) - h;
  const double ox = std::max(qx, 0.0), oy = std::max(qy, 0.0), oz = std::max(qz, 0.0);
  return std::sqrt(ox * ox + oy * oy + oz * oz) + std::min(std::max({qx, qy, qz}), 0.0);
}

// Brute force: distance to the nearest triangle, and the generalised winding number
// (solid angles, van Oosterom & Strackee) — independent of the BVH and pseudo-normals.
void brute_force(const TriMesh& m, const double p[3], double* dist, double* winding) {
  const at::Tensor v = m.vertices.to(at::kDouble).contiguous();
  const double* vp = v.data_ptr<double>();
  const int64_t* fp = m.faces.data_ptr<int64_t>();
  double best = 1e300, omega = 0;
  for (int64_t f = 0; f < m.num_faces(); ++f) {
    Vec3 c[3];
    for (int k = 0; k < 3; ++k) {
      const double* q = vp + 3 * fp[3 * f + k];
      c[k] = {q[0], q[1], q[2]};
    }
    const Vec3 pt{p[0], p[1], p[2]};
    const TrianglePoint tp = closest_point_on_triangle(pt, c[0], c[1], c[2]);
    best = std::min(best, norm(pt - tp.point));
    const Vec3 a = c[0] - pt, b = c[1] - pt, cc = c[2] - pt;
    const double la = norm(a), lb = norm(b), lc = norm(cc);
    const double num = dot(a, cross(b, cc));
    const double den = la * lb * lc + dot(a, b) * lc + dot(b, cc) * la + dot(cc, a) * lb;
    omega += 2 * std::atan2(num, den);
  }
  *dist = best;
  *winding = omega / (4 * kPi);
}

}  // namespace

TEST(MeshDistance, CubeSignedDistanceIsExact) {
  const TriMesh cube = make_box(1, 1, 1, 3);
  const MeshDistance md(cube.vertices, cube.faces);
  at::manual_seed(4);
  at::Tensor q = (at::rand({4000, 3}, at::kDouble) * 2 - 1) * 2.0;
  // Points near faces, edges and corners (the hard cases for pseudo-normals).
  q = at::cat(
      {q, at::tensor({1.0 + 1e-4, 0.3,   0.2,   1.0 - 1e-4, 0.3,  0.2, 1.2, 1.3, 0.1, 1.1, 1.1,
                      1.1,        0.999, 0.999, 0.999,      -1.5, 0.0, 1.5, 0.0, 0.0, 0.0},
                     at::kDouble)
              .view({-1, 3})});
  const at::Tensor sd = md.signed_distance(q);
  ASSERT_EQ(sd.scalar_type(), at::kDouble);
  for (int64_t i = 0; i < q.size(0); ++i) {
    const double expect =
        box_sdf(q[i][0].item<double>(), q[i][1].item<double>(), q[i][2].item<double>(), 1.0);
    ASSERT_NEAR(sd[i].item<double>(), expect, 1e-9) << "query " << i;
  }
}

TEST(MeshDistance, SphereAgainstBruteForceAndWindingNumbers) {
  const TriMesh sphere = make_icosphere(3, 0.8, 0.1, -0.2, 0.05);
  const MeshDistance md(sphere.vertices, sphere.faces);
  at::manual_seed(7);
  const at::Tensor dir = at::randn({300, 3}, at::kDouble);
  const at::Tensor r = at::rand({300, 1}, at::kDouble) * 1.6;  // inside and outside
  const at::Tensor q = dir / dir.norm(2, -1, true) * r + at::tensor({0.1, -0.2, 0.05}, at::kDouble);
  const at::Tensor sd = md.signed_distance(q);
  const ClosestPoints cp = md.closest_points(q);
  for (int64_t i = 0; i < q.size(0); ++i) {
    const double p[3] = {q[i][0].item<double>(), q[i][1].item<double>(), q[i][2].item<double>()};
    double dist = 0, wn = 0;
    brute_force(sphere, p, &dist, &wn);
    EXPECT_NEAR(std::abs(sd[i].item<double>()), dist, 1e-12);
    EXPECT_NEAR(cp.distances[i].item<double>(), dist, 1e-12);
    EXPECT_NEAR(std::abs(wn), wn > 0.5 ? 1.0 : 0.0, 1e-6);
    EXPECT_EQ(sd[i].item<double>() < 0, wn > 0.5) << "query " << i;
    // The closest point lies on its face at the reported barycentric coordinates.
    const int64_t f = cp.faces[i].item<int64_t>();
    at::Tensor on_face = at::zeros({3}, at::kDouble);
    for (int k = 0; k < 3; ++k) {
      on_face += cp.barycentric[i][k] * sphere.vertices[sphere.faces[f][k]].to(at::kDouble);
    }
    EXPECT_TRUE(at::allclose(on_face, cp.points[i], 1e-6, 1e-6));
  }
}

TEST(MeshDistance, ManyQueriesAreFast) {
  const TriMesh sphere = make_icosphere(6);  // 81,920 faces
  const auto t0 = std::chrono::steady_clock::now();
  const MeshDistance md(sphere.vertices, sphere.faces);
  const auto t1 = std::chrono::steady_clock::now();
  at::manual_seed(2);
  // 1e5 queries within ±20 % of the surface (the use case: points near a body), plus a few deep
  // inside, where every triangle is almost equally far (the worst case for any BVH).
  const at::Tensor dir = at::randn({100000, 3});
  const at::Tensor r = 0.8 + 0.4 * at::rand({100000, 1});
  const at::Tensor q = at::cat({dir / dir.norm(2, -1, true) * r, at::randn({500, 3}) * 0.1});
  const at::Tensor sd = md.signed_distance(q);
  const auto t2 = std::chrono::steady_clock::now();
  const double build = std::chrono::duration<double>(t1 - t0).count();
  const double query = std::chrono::duration<double>(t2 - t1).count();
  std::printf("[ timing ] BVH build over %lld faces %.3f s, %lld signed-distance queries %.3f s\n",
              static_cast<long long>(sphere.num_faces()), build, static_cast<long long>(q.size(0)),
              query);
  // Against the analytic sphere: error bounded by the chord sagitta of the tessellation.
  const at::Tensor analytic = q.norm(2, -1).to(at::kDouble) - 1.0;
  EXPECT_LT((sd.to(at::kDouble) - analytic).abs().max().item<double>(), 2e-4);
  EXPECT_LT(query, 30.0);
}

TEST(PointIndex, MatchesBruteForce) {
  at::manual_seed(11);
  const at::Tensor pts = at::rand({2000, 3});
  const at::Tensor q = at::rand({100, 3});
  const PointIndex index(pts);
  EXPECT_EQ(index.size(), 2000);
  const auto [idx, d2] = index.knn(q, 5);
  const at::Tensor all = at::cdist(q.to(at::kDouble), pts.to(at::kDouble)).pow(2);
  const auto [ref_d, ref_i] = all.topk(5, 1, /*largest=*/false, /*sorted=*/true);
  EXPECT_TRUE(at::equal(idx, ref_i));
  EXPECT_TRUE(at::allclose(d2.to(at::kDouble), ref_d, 1e-5, 1e-6));
  EXPECT_TRUE(at::equal(index.nearest(q), ref_i.select(1, 0)));
  // k larger than the cloud is clamped.
  const PointIndex small(pts.narrow(0, 0, 3));
  EXPECT_EQ(small.knn(q, 10).first.size(1), 3);
}

namespace {

// The nearest of `points` (N,2) to each query (Q,2) by exhaustive search, lowest index on ties
// and −1 without a finite point: (Q) int64.
at::Tensor brute_force_nearest(const at::Tensor& points, const at::Tensor& queries) {
  const at::Tensor pd = points.to(at::kDouble), qd = queries.to(at::kDouble);
  const auto p = pd.accessor<double, 2>(), q = qd.accessor<double, 2>();
  at::Tensor out = at::full({qd.size(0)}, -1, at::kLong);
  auto o = out.accessor<int64_t, 1>();
  for (int64_t i = 0; i < qd.size(0); ++i) {
    double best = INFINITY;
    for (int64_t j = 0; j < pd.size(0); ++j) {
      const double dx = p[j][0] - q[i][0], dy = p[j][1] - q[i][1];
      if (dx * dx + dy * dy < best) best = dx * dx + dy * dy, o[i] = j;
    }
  }
  return out;
}

}  // namespace

TEST(PlaneIndex, MatchesBruteForceInsideAroundAndFarFromThePoints) {
  at::manual_seed(12);
  // Sparse points, a dense cluster, duplicated points (equally near: the lower index wins) and
  // one non-finite point that is never returned; queries inside, around and far outside.
  at::Tensor pts = at::cat({at::rand({300, 2}) * 100, at::rand({400, 2}) * 5 + 20});
  pts = at::cat({pts, pts.narrow(0, 0, 50), at::tensor({NAN, 1.f}).view({1, 2})});
  const at::Tensor q = at::cat({at::rand({300, 2}) * 100, at::rand({200, 2}) * 600 - 250,
                                at::tensor({5e3f, -1e3f, NAN, 0.f}).view({2, 2})});
  const PlaneIndex index(pts);
  EXPECT_EQ(index.size(), pts.size(0));
  const at::Tensor got = index.nearest(q);
  const at::Tensor want = brute_force_nearest(pts.narrow(0, 0, pts.size(0) - 1), q);
  want[q.size(0) - 1] = -1;  // the non-finite query
  EXPECT_TRUE(at::equal(got, want));
  EXPECT_LT(got.narrow(0, 0, 300).max().item<int64_t>(), 700);  // a duplicate's lower index
}

TEST(PlaneIndex, HandlesPointsOnALineOnePointAndNone) {
  const at::Tensor line = at::stack({at::linspace(0, 99, 100), at::zeros({100})}, 1);
  const at::Tensor q = at::tensor({10.2f, 3.f, -5.f, -1.f, 150.f, 40.f}).view({3, 2});
  EXPECT_TRUE(at::equal(PlaneIndex(line).nearest(q), brute_force_nearest(line, q)));
  // One far outlier makes the buckets as large as the whole line.
  const at::Tensor outlier = at::cat({line, at::tensor({1e5f, -3e4f}).view({1, 2})});
  EXPECT_TRUE(at::equal(PlaneIndex(outlier).nearest(q), brute_force_nearest(outlier, q)));
  EXPECT_TRUE(at::equal(PlaneIndex(line.narrow(0, 7, 1)).nearest(q), at::zeros({3}, at::kLong)));
  EXPECT_TRUE(at::equal(PlaneIndex(at::zeros({0, 2})).nearest(q), at::full({3}, -1, at::kLong)));
}
