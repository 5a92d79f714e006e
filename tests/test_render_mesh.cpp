#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "dama/core/error.h"
#include "dama/render/mesh_renderer.h"
#include "support/test_support.h"

using namespace dama;
using geometry::Camera;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Camera at the origin looking along +z (world = camera frame).
Camera axis_camera(int w, int h, double f, double cx, double cy) {
  Camera cam;
  cam.name = "axis";
  cam.width = w;
  cam.height = h;
  cam.K = {f, 0, cx, 0, f, cy, 0, 0, 1};
  cam.world_to_camera = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  return cam;
}

// World point at depth z that projects to pixel (x, y).
std::vector<float> at_pixel(const Camera& c, double x, double y, double z) {
  return {static_cast<float>((x - c.cx()) / c.fx() * z),
          static_cast<float>((y - c.cy()) / c.fy() * z), static_cast<float>(z)};
}

render::MeshRenderInput triangle(const std::vector<std::vector<float>>& pts) {
  render::MeshRenderInput m;
  std::vector<float> flat;
  for (const auto& p : pts) flat.insert(flat.end(), p.begin(), p.end());
  m.vertices = torch::tensor(flat).view({-1, 3});
  m.faces = torch::tensor(std::vector<std::int64_t>{0, 1, 2}).view({1, 3});
  return m;
}

}  // namespace

TEST(MeshRenderer, TriangleCoversExactlyItsPixelCentresAtItsDepth) {
  const Camera cam = axis_camera(64, 48, 100.0, 30.3, 20.7);
  const auto m = triangle({at_pixel(cam, 10.2, 5.1, 2.0), at_pixel(cam, 50.7, 8.3, 2.0),
                           at_pixel(cam, 14.9, 40.6, 2.0)});
  const auto out = render::render_mesh(m, cam);
  const auto alpha = out.alpha.accessor<float, 3>();
  const auto depth = out.depth.accessor<float, 3>();
  const auto face = out.face_id.accessor<std::int64_t, 2>();
  // Independent inside test: same-side test against each edge in double precision.
  const double X[3] = {10.2, 50.7, 14.9}, Y[3] = {5.1, 8.3, 40.6};
  int expected = 0, got = 0;
  for (int r = 0; r < 48; ++r) {
    for (int c = 0; c < 64; ++c) {
      const double px = c + 0.5, py = r + 0.5;
      bool inside = true;
      for (int k = 0; k < 3; ++k) {
        const int a = k, b = (k + 1) % 3, o = (k + 2) % 3;
        const double side = (X[b] - X[a]) * (py - Y[a]) - (Y[b] - Y[a]) * (px - X[a]);
        const double ref = (X[b] - X[a]) * (Y[o] - Y[a]) - (Y[b] - Y[a]) * (X[o] - X[a]);
        inside = inside && side * ref >= 0;
      }
      expected += inside;
      got += alpha[r][c][0] > 0;
      ASSERT_EQ(alpha[r][c][0] > 0, inside) << "pixel " << c << "," << r;
      if (inside) {
        EXPECT_NEAR(depth[r][c][0], 2.0, 1e-5);
        EXPECT_EQ(face[r][c], 0);
      } else {
        EXPECT_EQ(face[r][c], -1);
      }
    }
  }
  EXPECT_GT(expected, 300);
  EXPECT_EQ(expected, got);
}

TEST(MeshRenderer, TiltedTriangleDepthAndColoursArePerspectiveCorrect) {
  const Camera cam = axis_camera(80, 80, 90.0, 40.0, 40.0);
  // Plane z = 2 + 0.8 x; vertex colour red channel = world x (an affine function of the 3D point).
  std::vector<std::vector<float>> pts = {{-0.6f, -0.5f, 0.f}, {0.5f, -0.4f, 0.f}, {0.f, 0.6f, 0.f}};
  for (auto& p : pts) p[2] = 2.0f + 0.8f * p[0];
  auto m = triangle(pts);
  m.vertex_colors =
      torch::tensor({pts[0][0], 0.f, 0.f, pts[1][0], 0.f, 0.f, pts[2][0], 0.f, 0.f}).view({3, 3});
  const auto out = render::render_mesh(m, cam);
  const auto depth = out.depth.accessor<float, 3>();
  const auto rgb = out.rgb.accessor<float, 3>();
  int checked = 0;
  for (int r = 0; r < 80; ++r) {
    for (int c = 0; c < 80; ++c) {
      if (out.face_id[r][c].item<std::int64_t>() < 0) continue;
      const double u = (c + 0.5 - 40.0) / 90.0;
      const double t = 2.0 / (1.0 - 0.8 * u);  // ray (u t, v t, t) meets the plane
      EXPECT_NEAR(depth[r][c][0], t, 1e-4);
      EXPECT_NEAR(rgb[r][c][0], u * t, 1e-4);  // world x at the hit point
      ++checked;
    }
  }
  EXPECT_GT(checked, 500);
}

TEST(MeshRenderer, SphereSilhouetteAreaMatchesProjection) {
  // UV sphere of radius R at distance D on the optical axis: silhouette radius f·tan(asin(R/D)).
  const int rings = 96, segments = 192;
  const double R = 0.5, D = 3.0;
  std::vector<float> v;
  std::vector<std::int64_t> f;
  for (int i = 0; i <= rings; ++i) {
    const double th = kPi * i / rings;
    for (int j = 0; j < segments; ++j) {
      const double ph = 2 * kPi * j / segments;
      v.insert(v.end(), {static_cast<float>(R * std::sin(th) * std::cos(ph)),
                         static_cast<float>(R * std::cos(th)),
                         static_cast<float>(D + R * std::sin(th) * std::sin(ph))});
    }
  }
  for (int i = 0; i < rings; ++i) {
    for (int j = 0; j < segments; ++j) {
      const int a = i * segments + j, b = i * segments + (j + 1) % segments;
      f.insert(f.end(), {a, a + segments, b, b, a + segments, b + segments});
    }
  }
  render::MeshRenderInput m;
  m.vertices = torch::tensor(v).view({-1, 3});
  m.faces = torch::tensor(f).view({-1, 3});
  const Camera cam = axis_camera(200, 200, 300.0, 100.0, 100.0);
  render::MeshRenderSettings s;
  s.supersample = 4;
  const auto out = render::render_mesh(m, cam, s);
  const double radius = 300.0 * std::tan(std::asin(R / D));
  const double expected = kPi * radius * radius;
  EXPECT_NEAR(out.alpha.sum().item<double>(), expected, 0.01 * expected);
  EXPECT_NEAR((out.face_id >= 0).sum().item<double>(), expected, 0.015 * expected);
  // Normals face the camera (negative z component towards a camera looking along +z).
  EXPECT_LT(out.normals[100][100][2].item<float>(), -0.99f);
}

TEST(MeshRenderer, LabelsComeFromTheFrontMostSurface) {
  const Camera cam = axis_camera(32, 32, 40.0, 16.0, 16.0);
  render::MeshRenderInput m;
  // Two overlapping squares: label 4 at z = 2 (front) drawn after label 5 at z = 3 (back), and vice
  // versa.
  m.vertices =
      torch::tensor({-1.f,  -1.f,  3.f, 1.f, -1.f,  3.f, 1.f, 1.f, 3.f, -1.f,  1.f, 3.f,  //
                     -0.5f, -0.5f, 2.f, 1.f, -0.5f, 2.f, 1.f, 1.f, 2.f, -0.5f, 1.f, 2.f})
          .view({-1, 3});
  m.faces =
      torch::tensor(std::vector<std::int64_t>{4, 5, 6, 4, 6, 7, 0, 1, 2, 0, 2, 3}).view({-1, 3});
  m.face_labels = torch::tensor(std::vector<std::int64_t>{4, 4, 5, 5});
  const auto out = render::render_mesh(m, cam);
  EXPECT_EQ(out.labels[24][24].item<int>(), 4);  // both cover it; the nearer (z = 2) wins
  EXPECT_EQ(out.labels[4][4].item<int>(), 5);    // only the back square
  EXPECT_NEAR(out.depth[24][24][0].item<float>(), 2.0f, 1e-5);
  EXPECT_EQ(out.labels[31][31].item<int>(), 4);
}

TEST(MeshRenderer, TextureIsSampledBilinearly) {
  const Camera cam = axis_camera(64, 64, 64.0, 32.0, 32.0);
  render::MeshRenderInput m;
  m.vertices =
      torch::tensor({-1.f, -1.f, 2.f, 1.f, -1.f, 2.f, 1.f, 1.f, 2.f, -1.f, 1.f, 2.f}).view({-1, 3});
  m.faces = torch::tensor(std::vector<std::int64_t>{0, 1, 2, 0, 2, 3}).view({-1, 3});
  m.face_uvs =
      torch::tensor({0.f, 0.f, 1.f, 0.f, 1.f, 1.f, 0.f, 0.f, 1.f, 1.f, 0.f, 1.f}).view({2, 3, 2});
  // 2x2 texture: left column black, right column white → a horizontal ramp across the middle.
  m.texture =
      torch::tensor({0.f, 0.f, 0.f, 1.f, 1.f, 1.f, 0.f, 0.f, 0.f, 1.f, 1.f, 1.f}).view({2, 2, 3});
  const auto out = render::render_mesh(m, cam);
  // The square spans pixels 0..64, u = x / 64; bilinear ramp between texel centres 0.25 and 0.75.
  for (int c : {20, 32, 40, 44}) {
    const double u = (c + 0.5) / 64.0;
    const double expected = std::clamp((u - 0.25) / 0.5, 0.0, 1.0);
    EXPECT_NEAR(out.rgb[32][c][1].item<float>(), expected, 1e-4) << c;
  }
  // Vertex colours multiply the texture (glTF's base colour × COLOR_0).
  m.vertex_colors = torch::tensor({0.5f, 1.f, 0.25f}).repeat({4, 1});
  const auto tinted = render::render_mesh(m, cam);
  EXPECT_NEAR(tinted.rgb[32][44][0].item<float>(), 0.5f * out.rgb[32][44][0].item<float>(), 1e-5);
  EXPECT_NEAR(tinted.rgb[32][44][1].item<float>(), out.rgb[32][44][1].item<float>(), 1e-5);
  EXPECT_NEAR(tinted.rgb[32][44][2].item<float>(), 0.25f * out.rgb[32][44][2].item<float>(), 1e-5);
}

TEST(MeshRenderer, SupersamplingGivesFractionalEdgeCoverage) {
  const Camera cam = axis_camera(16, 16, 16.0, 8.0, 8.0);
  // A square whose left edge sits at pixel x = 4.5 exactly (half of column 4 covered).
  const auto a = at_pixel(cam, 4.5, -4, 1.0), b = at_pixel(cam, 20, -4, 1.0),
             c = at_pixel(cam, 20, 20, 1.0), d = at_pixel(cam, 4.5, 20, 1.0);
  render::MeshRenderInput m;
  std::vector<float> flat;
  for (const auto* p : {&a, &b, &c, &d}) flat.insert(flat.end(), p->begin(), p->end());
  m.vertices = torch::tensor(flat).view({-1, 3});
  m.faces = torch::tensor(std::vector<std::int64_t>{0, 1, 2, 0, 2, 3}).view({-1, 3});
  render::MeshRenderSettings s;
  s.supersample = 4;
  s.background = {0.f, 0.f, 1.f};
  const auto out = render::render_mesh(m, cam, s);
  EXPECT_NEAR(out.alpha[8][4][0].item<float>(), 0.5f, 1e-6);
  EXPECT_NEAR(out.alpha[8][5][0].item<float>(), 1.0f, 1e-6);
  EXPECT_NEAR(out.alpha[8][3][0].item<float>(), 0.0f, 1e-6);
  EXPECT_NEAR(out.rgb[8][4][2].item<float>(), 0.5f * 0.7f + 0.5f,
              1e-5);  // grey over blue background
}

TEST(MeshRenderer, RejectsBadInput) {
  const Camera cam = axis_camera(8, 8, 8.0, 4.0, 4.0);
  render::MeshRenderInput m = triangle({{0, 0, 1}, {1, 0, 1}, {0, 1, 1}});
  m.faces = torch::tensor(std::vector<std::int64_t>{0, 1, 3}).view({1, 3});
  EXPECT_DAMA_ERROR(render::render_mesh(m, cam), "out of range");
  m.faces = torch::tensor(std::vector<std::int64_t>{0, 1, 2}).view({1, 3});
  m.face_labels = torch::tensor(std::vector<std::int64_t>{1, 2});
  EXPECT_DAMA_ERROR(render::render_mesh(m, cam), "face_labels");
}
