#include "dama/render/mesh_renderer.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "dama/core/error.h"
#include "dama/geometry/small_vectors.h"

namespace dama::render {
namespace {

using geometry::Vec3;

// A triangle in screen space at one sampling scale.
struct ScreenTriangle {
  float x[3], y[3], inv_z[3];
  float inv_area;
  int row_min, row_max, col_min, col_max;  // inclusive sample bounds
  bool valid;
};

// The front-most face and its perspective-correct barycentrics at every sample.
struct Visibility {
  int width = 0, height = 0;
  std::vector<float> depth;        // camera z, +inf where empty
  std::vector<std::int64_t> face;  // −1 where empty
  std::vector<float> bary;         // 3 per sample
};

std::vector<ScreenTriangle> project_triangles(const float* verts, const std::int64_t* faces,
                                              std::int64_t nf, const geometry::Camera& cam,
                                              int scale, int width, int height, float near_plane) {
  std::vector<ScreenTriangle> tris(nf);
  at::parallel_for(0, nf, 1024, [&](std::int64_t begin, std::int64_t end) {
    for (std::int64_t f = begin; f < end; ++f) {
      ScreenTriangle& t = tris[f];
      t.valid = true;
      for (int k = 0; k < 3; ++k) {
        const float* v = verts + 3 * faces[3 * f + k];
        const Vec3 p = cam.project({v[0], v[1], v[2]});
        if (!(p.z >= near_plane)) {
          t.valid = false;
          break;
        }
        t.x[k] = static_cast<float>(p.x * scale);
        t.y[k] = static_cast<float>(p.y * scale);
        t.inv_z[k] = static_cast<float>(1.0 / p.z);
      }
      if (!t.valid) continue;
      const float area =
          (t.x[1] - t.x[0]) * (t.y[2] - t.y[0]) - (t.y[1] - t.y[0]) * (t.x[2] - t.x[0]);
      if (!(std::abs(area) > 1e-12f)) {
        t.valid = false;
        continue;
      }
      t.inv_area = 1.0f / area;
      const float xmin = std::min({t.x[0], t.x[1], t.x[2]}),
                  xmax = std::max({t.x[0], t.x[1], t.x[2]});
      const float ymin = std::min({t.y[0], t.y[1], t.y[2]}),
                  ymax = std::max({t.y[0], t.y[1], t.y[2]});
      // Samples sit at integer + 0.5.
      t.col_min = std::max(0, static_cast<int>(std::ceil(xmin - 0.5f)));
      t.col_max = std::min(width - 1, static_cast<int>(std::floor(xmax - 0.5f)));
      t.row_min = std::max(0, static_cast<int>(std::ceil(ymin - 0.5f)));
      t.row_max = std::min(height - 1, static_cast<int>(std::floor(ymax - 0.5f)));
      if (t.col_min > t.col_max || t.row_min > t.row_max) t.valid = false;
    }
  });
  return tris;
}

float edge(float ax, float ay, float bx, float by, float px, float py) {
  return (bx - ax) * (py - ay) - (by - ay) * (px - ax);
}

// Rasterizes the triangles `band` (face ids in increasing order) into rows [row_begin, row_end).
void rasterize_band(const std::vector<ScreenTriangle>& tris, const std::vector<std::int32_t>& band,
                    int row_begin, int row_end, Visibility& vis) {
  const int w = vis.width;
  for (const std::int32_t f : band) {
    const ScreenTriangle& t = tris[f];
    if (!t.valid || t.row_max < row_begin || t.row_min >= row_end) continue;
    const int r0 = std::max(t.row_min, row_begin), r1 = std::min(t.row_max, row_end - 1);
    for (int r = r0; r <= r1; ++r) {
      const float py = r + 0.5f;
      for (int c = t.col_min; c <= t.col_max; ++c) {
        const float px = c + 0.5f;
        // Screen barycentrics, positive inside whatever the winding (inv_area carries the sign).
        const float l0 = edge(t.x[1], t.y[1], t.x[2], t.y[2], px, py) * t.inv_area;
        const float l1 = edge(t.x[2], t.y[2], t.x[0], t.y[0], px, py) * t.inv_area;
        const float l2 = 1.0f - l0 - l1;
        if (l0 < 0 || l1 < 0 || l2 < 0) continue;
        const float inv_z = l0 * t.inv_z[0] + l1 * t.inv_z[1] + l2 * t.inv_z[2];
        const float z = 1.0f / inv_z;
        const std::size_t s = static_cast<std::size_t>(r) * w + c;
        if (z >= vis.depth[s]) continue;
        vis.depth[s] = z;
        vis.face[s] = static_cast<std::int64_t>(f);
        vis.bary[3 * s + 0] = l0 * t.inv_z[0] * z;
        vis.bary[3 * s + 1] = l1 * t.inv_z[1] * z;
        vis.bary[3 * s + 2] = l2 * t.inv_z[2] * z;
      }
    }
  }
}

// vertices: (V,3) float32 contiguous; faces: (F,3) int64 contiguous.
Visibility compute_visibility(const at::Tensor& vertices, const at::Tensor& faces,
                              const geometry::Camera& cam, int scale, float near_plane) {
  Visibility vis;
  vis.width = cam.width * scale;
  vis.height = cam.height * scale;
  const std::size_t n = static_cast<std::size_t>(vis.width) * vis.height;
  vis.depth.assign(n, std::numeric_limits<float>::infinity());
  vis.face.assign(n, -1);
  vis.bary.assign(3 * n, 0.f);
  const auto tris = project_triangles(vertices.data_ptr<float>(), faces.data_ptr<std::int64_t>(),
                                      faces.size(0), cam, scale, vis.width, vis.height, near_plane);
  constexpr int kBandRows = 8;
  const int bands = (vis.height + kBandRows - 1) / kBandRows;
  // Bin the triangles by band first, so each band only visits its own triangles.
  std::vector<std::vector<std::int32_t>> band_faces(static_cast<std::size_t>(bands));
  for (std::size_t f = 0; f < tris.size(); ++f) {
    if (!tris[f].valid) continue;
    for (int b = tris[f].row_min / kBandRows; b <= tris[f].row_max / kBandRows; ++b) {
      band_faces[b].push_back(static_cast<std::int32_t>(f));
    }
  }
  at::parallel_for(0, bands, 1, [&](std::int64_t b0, std::int64_t b1) {
    for (std::int64_t b = b0; b < b1; ++b) {
      rasterize_band(tris, band_faces[b], static_cast<int>(b * kBandRows),
                     std::min(vis.height, static_cast<int>((b + 1) * kBandRows)), vis);
    }
  });
  return vis;
}

// Prepared, contiguous float32/int64 views of the input (with defaults filled in).
struct PreparedMesh {
  at::Tensor vertices, faces, vertex_colors, face_colors, face_uvs, texture, normals, labels;
};

at::Tensor area_weighted_normals(const at::Tensor& v, const at::Tensor& f) {
  const auto a = v.index_select(0, f.select(1, 0));
  const auto b = v.index_select(0, f.select(1, 1));
  const auto c = v.index_select(0, f.select(1, 2));
  const auto fn = at::cross(b - a, c - a, 1);  // length = 2 · area
  auto vn = at::zeros_like(v);
  for (int k = 0; k < 3; ++k) vn.index_add_(0, f.select(1, k), fn);
  return geometry::unit_vectors(vn, 1e-12);
}

PreparedMesh prepare(const MeshRenderInput& in) {
  require(in.vertices.defined() && in.vertices.dim() == 2 && in.vertices.size(1) == 3,
          "render_mesh", "vertices must be (V,3)");
  require(in.faces.defined() && in.faces.dim() == 2 && in.faces.size(1) == 3, "render_mesh",
          "faces must be (F,3)");
  PreparedMesh m;
  m.vertices = in.vertices.to(at::kFloat).contiguous();
  m.faces = in.faces.to(at::kLong).contiguous();
  const std::int64_t nv = m.vertices.size(0), nf = m.faces.size(0);
  if (nf > 0) {
    require(m.faces.min().item<std::int64_t>() >= 0 && m.faces.max().item<std::int64_t>() < nv,
            "render_mesh", "face index out of range");
  }
  auto check_rows = [](const at::Tensor& t, std::int64_t rows, const char* what) {
    require(!t.defined() || t.size(0) == rows, "render_mesh",
            std::string(what) + " has the wrong row count");
  };
  check_rows(in.vertex_colors, nv, "vertex_colors");
  check_rows(in.vertex_normals, nv, "vertex_normals");
  check_rows(in.face_colors, nf, "face_colors");
  check_rows(in.face_uvs, nf, "face_uvs");
  check_rows(in.face_labels, nf, "face_labels");
  if (in.vertex_colors.defined()) m.vertex_colors = in.vertex_colors.to(at::kFloat).contiguous();
  if (in.face_colors.defined()) m.face_colors = in.face_colors.to(at::kFloat).contiguous();
  if (in.texture.defined()) {
    require(in.face_uvs.defined(), "render_mesh", "a texture needs face_uvs");
    m.texture = in.texture.to(at::kFloat).contiguous();
    m.face_uvs = in.face_uvs.to(at::kFloat).contiguous();
  }
  m.normals = in.vertex_normals.defined() ? in.vertex_normals.to(at::kFloat).contiguous()
                                          : area_weighted_normals(m.vertices, m.faces).contiguous();
  m.labels = in.face_labels.defined() ? in.face_labels.to(at::kLong).contiguous()
                                      : at::zeros({nf}, at::kLong);
  return m;
}

void sample_texture(const at::Tensor& tex, float u, float v, float out[3]) {
  const int th = static_cast<int>(tex.size(0)), tw = static_cast<int>(tex.size(1));
  const float* t = tex.data_ptr<float>();
  const float x = std::clamp(u, 0.f, 1.f) * tw - 0.5f, y = std::clamp(v, 0.f, 1.f) * th - 0.5f;
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const float fx = x - x0, fy = y - y0;
  for (int ch = 0; ch < 3; ++ch) out[ch] = 0;
  for (int dy = 0; dy < 2; ++dy) {
    for (int dx = 0; dx < 2; ++dx) {
      const int xi = std::clamp(x0 + dx, 0, tw - 1), yi = std::clamp(y0 + dy, 0, th - 1);
      const float wgt = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy);
      for (int ch = 0; ch < 3; ++ch)
        out[ch] += wgt * t[(static_cast<std::size_t>(yi) * tw + xi) * 3 + ch];
    }
  }
}

// Colour and camera-facing normal of face f at barycentrics b.
void shade(const PreparedMesh& m, const geometry::Camera& cam, const MeshLighting& light,
           std::int64_t f, const float* b, float rgb[3], float normal[3]) {
  const std::int64_t* fv = m.faces.data_ptr<std::int64_t>() + 3 * f;
  const float* V = m.vertices.data_ptr<float>();
  const float* N = m.normals.data_ptr<float>();
  float p[3] = {0, 0, 0}, n[3] = {0, 0, 0};
  for (int k = 0; k < 3; ++k) {
    for (int d = 0; d < 3; ++d) {
      p[d] += b[k] * V[3 * fv[k] + d];
      n[d] += b[k] * N[3 * fv[k] + d];
    }
  }
  const Vec3 eye = cam.centre();
  const double view_dot = (p[0] - eye.x) * n[0] + (p[1] - eye.y) * n[1] + (p[2] - eye.z) * n[2];
  const float len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  const float sign = (view_dot > 0 ? -1.f : 1.f) / std::max(len, 1e-12f);
  for (int d = 0; d < 3; ++d) normal[d] = n[d] * sign;

  if (m.texture.defined()) {
    const float* uv = m.face_uvs.data_ptr<float>() + 6 * f;
    sample_texture(m.texture, b[0] * uv[0] + b[1] * uv[2] + b[2] * uv[4],
                   b[0] * uv[1] + b[1] * uv[3] + b[2] * uv[5], rgb);
    if (m.vertex_colors.defined()) {
      const float* C = m.vertex_colors.data_ptr<float>();
      for (int d = 0; d < 3; ++d)
        rgb[d] *= b[0] * C[3 * fv[0] + d] + b[1] * C[3 * fv[1] + d] + b[2] * C[3 * fv[2] + d];
    }
  } else if (m.vertex_colors.defined()) {
    const float* C = m.vertex_colors.data_ptr<float>();
    for (int d = 0; d < 3; ++d)
      rgb[d] = b[0] * C[3 * fv[0] + d] + b[1] * C[3 * fv[1] + d] + b[2] * C[3 * fv[2] + d];
  } else if (m.face_colors.defined()) {
    for (int d = 0; d < 3; ++d) rgb[d] = m.face_colors.data_ptr<float>()[3 * f + d];
  } else {
    for (int d = 0; d < 3; ++d) rgb[d] = 0.7f;
  }
  if (light.enabled) {
    const auto& l = light.direction;
    const float ll = std::sqrt(l[0] * l[0] + l[1] * l[1] + l[2] * l[2]);
    const float ndl = std::max(0.f, (normal[0] * l[0] + normal[1] * l[1] + normal[2] * l[2]) / ll);
    const float k = light.ambient + light.diffuse * ndl;
    for (int d = 0; d < 3; ++d) rgb[d] *= k;
  }
}

}  // namespace

MeshRenderResult render_mesh(const MeshRenderInput& input, const geometry::Camera& cam,
                             const MeshRenderSettings& settings) {
  geometry::validate_camera(cam, cam.name.empty() ? "camera" : cam.name);
  require(settings.supersample >= 1 && settings.supersample <= 8, "render_mesh",
          "supersample must be 1..8");
  const PreparedMesh m = prepare(input);
  const int H = cam.height, W = cam.width, s = settings.supersample;

  MeshRenderResult out;
  out.labels = at::zeros({H, W}, at::kByte);
  out.depth = at::zeros({H, W, 1}, at::kFloat);
  out.face_id = at::full({H, W}, -1, at::kLong);
  out.normals = at::zeros({H, W, 3}, at::kFloat);
  out.rgb = at::zeros({H, W, 3}, at::kFloat);
  out.alpha = at::zeros({H, W, 1}, at::kFloat);

  // Pixel-centre pass: labels, depth, face ids, normals (and RGB when not supersampling).
  const Visibility centre = compute_visibility(m.vertices, m.faces, cam, 1, settings.near_plane);
  auto* labels = out.labels.data_ptr<std::uint8_t>();
  auto* depth = out.depth.data_ptr<float>();
  auto* face = out.face_id.data_ptr<std::int64_t>();
  auto* normals = out.normals.data_ptr<float>();
  auto* rgb = out.rgb.data_ptr<float>();
  auto* alpha = out.alpha.data_ptr<float>();
  const std::int64_t* face_labels = m.labels.data_ptr<std::int64_t>();
  at::parallel_for(0, static_cast<std::int64_t>(H) * W, 4096,
                   [&](std::int64_t begin, std::int64_t end) {
                     for (std::int64_t i = begin; i < end; ++i) {
                       const std::int64_t f = centre.face[i];
                       if (f < 0) {
                         for (int d = 0; d < 3; ++d) rgb[3 * i + d] = settings.background[d];
                         continue;
                       }
                       float c[3];
                       shade(m, cam, settings.lighting, f, &centre.bary[3 * i], c, &normals[3 * i]);
                       labels[i] = static_cast<std::uint8_t>(face_labels[f]);
                       depth[i] = centre.depth[i];
                       face[i] = f;
                       alpha[i] = 1.f;
                       for (int d = 0; d < 3; ++d) rgb[3 * i + d] = c[d];
                     }
                   });
  if (s == 1) return out;

  // Supersampled pass: RGB and coverage averaged over s×s samples.
  const Visibility fine = compute_visibility(m.vertices, m.faces, cam, s, settings.near_plane);
  const float inv = 1.0f / static_cast<float>(s * s);
  at::parallel_for(0, H, 4, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r) {
      for (int c = 0; c < W; ++c) {
        float acc[3] = {0, 0, 0}, cover = 0;
        for (int sy = 0; sy < s; ++sy) {
          for (int sx = 0; sx < s; ++sx) {
            const std::size_t j = (static_cast<std::size_t>(r) * s + sy) * fine.width + c * s + sx;
            const std::int64_t f = fine.face[j];
            if (f < 0) {
              for (int d = 0; d < 3; ++d) acc[d] += settings.background[d];
              continue;
            }
            float col[3], nrm[3];
            shade(m, cam, settings.lighting, f, &fine.bary[3 * j], col, nrm);
            for (int d = 0; d < 3; ++d) acc[d] += col[d];
            cover += 1;
          }
        }
        const std::size_t i = static_cast<std::size_t>(r) * W + c;
        for (int d = 0; d < 3; ++d) rgb[3 * i + d] = acc[d] * inv;
        alpha[i] = cover * inv;
      }
    }
  });
  return out;
}

}  // namespace dama::render
