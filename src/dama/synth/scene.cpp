#include "dama/synth/scene.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>

#include "dama/core/labels.h"
#include "dama/core/rng.h"
#include "dama/io/mesh_io.h"

namespace dama::synth {
namespace {

using geometry::Vec3;

// Compacts the faces `keep` of (vertices, faces) into a mesh of only the vertices they use.
ColoredMesh compact(const at::Tensor& vertices, const at::Tensor& colors, const at::Tensor& faces,
                    const std::vector<std::uint8_t>& keep) {
  const at::Tensor f = faces.contiguous();
  const int64_t* pf = f.data_ptr<int64_t>();
  std::vector<int64_t> remap(static_cast<std::size_t>(vertices.size(0)), -1), used, out;
  for (int64_t i = 0; i < f.size(0); ++i) {
    if (!keep[i]) continue;
    for (int k = 0; k < 3; ++k) {
      int64_t& r = remap[pf[3 * i + k]];
      if (r < 0) r = static_cast<int64_t>(used.size()), used.push_back(pf[3 * i + k]);
      out.push_back(r);
    }
  }
  const at::Tensor idx = at::tensor(used, at::kLong);
  ColoredMesh m;
  m.mesh.vertices = vertices.index_select(0, idx).contiguous();
  m.colors = colors.index_select(0, idx).contiguous();
  m.mesh.faces = at::tensor(out, at::kLong).view({-1, 3}).clone();
  return m;
}

}  // namespace

AvatarMesh avatar_mesh(const DressedAvatar& avatar) {
  AvatarMesh m;
  std::vector<at::Tensor> verts = {avatar.body_vertices}, faces = {avatar.body_faces},
                          colors = {avatar.body_colors}, labels;
  labels.push_back(at::full({avatar.body_faces.size(0)}, static_cast<int64_t>(kSkin), at::kLong));
  int64_t nv = avatar.body_vertices.size(0), nf = avatar.body_faces.size(0);
  m.face_start.push_back(0);
  for (std::size_t i = 0; i < avatar.garments.size(); ++i) {
    const GarmentMesh& g = avatar.garments[i];
    m.face_start.push_back(nf);
    verts.push_back(g.mesh.vertices);
    faces.push_back(g.mesh.faces + nv);
    colors.push_back(avatar.garment_colors[i]);
    labels.push_back(at::full({g.mesh.num_faces()}, static_cast<int64_t>(g.label()), at::kLong));
    nv += g.mesh.num_vertices();
    nf += g.mesh.num_faces();
  }
  m.face_start.push_back(nf);
  m.input.vertices = at::cat(verts, 0).contiguous();
  m.input.faces = at::cat(faces, 0).contiguous();
  m.input.vertex_colors = at::cat(colors, 0).contiguous();
  m.input.face_labels = at::cat(labels, 0).contiguous();
  return m;
}

render::MeshLighting scene_lighting() {
  render::MeshLighting light;
  light.enabled = true;
  light.direction = {0.25f, 1.0f, 0.35f};
  light.ambient = 0.6f;
  light.diffuse = 0.45f;
  return light;
}

ViewImages render_view(const AvatarMesh& mesh, const geometry::Camera& camera, int supersample) {
  render::MeshRenderSettings settings;
  settings.supersample = supersample;
  settings.background = {1.f, 1.f, 1.f};
  settings.lighting = scene_lighting();
  const render::MeshRenderResult r = render::render_mesh(mesh.input, camera, settings);
  ViewImages v;
  // The renderer composites on white; PNG's alpha is straight, so divide the coverage out.
  const auto covered = r.alpha > 0;
  const auto straight = (r.rgb - (1 - r.alpha)) / r.alpha.clamp_min(1e-6);
  v.rgba = at::cat({at::where(covered, straight, at::ones_like(straight)).clamp(0, 1), r.alpha}, 2)
               .contiguous();
  v.labels = r.labels;
  v.depth = r.depth;
  v.face_id = r.face_id;
  return v;
}

ColoredMesh skin_surface(const DressedAvatar& avatar) {
  std::vector<std::uint8_t> keep(avatar.covered.size());
  for (std::size_t f = 0; f < keep.size(); ++f) keep[f] = avatar.covered[f] ? 0 : 1;
  return compact(avatar.body_vertices, avatar.body_colors, avatar.body_faces, keep);
}

ColoredMesh full_surface(const DressedAvatar& avatar, std::vector<int64_t>* render_face) {
  const ColoredMesh skin = skin_surface(avatar);
  std::vector<at::Tensor> verts = {skin.mesh.vertices}, faces = {skin.mesh.faces},
                          colors = {skin.colors};
  int64_t nv = skin.mesh.num_vertices();
  if (render_face) {
    render_face->clear();
    for (std::size_t f = 0; f < avatar.covered.size(); ++f) {
      if (!avatar.covered[f]) render_face->push_back(static_cast<int64_t>(f));
    }
  }
  int64_t start = avatar.body_faces.size(0);
  for (std::size_t i = 0; i < avatar.garments.size(); ++i) {
    const GarmentMesh& g = avatar.garments[i];
    verts.push_back(g.mesh.vertices);
    faces.push_back(g.mesh.faces + nv);
    colors.push_back(avatar.garment_colors[i]);
    nv += g.mesh.num_vertices();
    if (render_face) {
      for (int64_t f = 0; f < g.mesh.num_faces(); ++f) render_face->push_back(start + f);
    }
    start += g.mesh.num_faces();
  }
  ColoredMesh m;
  m.mesh.vertices = at::cat(verts, 0).contiguous();
  m.mesh.faces = at::cat(faces, 0).contiguous();
  m.colors = at::cat(colors, 0).contiguous();
  return m;
}

SurfaceSamples sample_surface(const ColoredMesh& mesh, int64_t count, std::uint64_t seed) {
  const at::Tensor v = mesh.mesh.vertices.to(at::kDouble).contiguous();
  const at::Tensor c = mesh.colors.to(at::kDouble).contiguous();
  const at::Tensor f = mesh.mesh.faces.contiguous();
  const double* pv = v.data_ptr<double>();
  const double* pc = c.data_ptr<double>();
  const int64_t* pf = f.data_ptr<int64_t>();
  const int64_t F = f.size(0);
  std::vector<double> cumulative(static_cast<std::size_t>(F));
  std::vector<Vec3> normal(static_cast<std::size_t>(F));
  double total = 0;
  auto vertex = [&](int64_t i) { return Vec3{pv[3 * i], pv[3 * i + 1], pv[3 * i + 2]}; };
  for (int64_t i = 0; i < F; ++i) {
    const Vec3 a = vertex(pf[3 * i]), b = vertex(pf[3 * i + 1]), cc = vertex(pf[3 * i + 2]);
    const Vec3 n = geometry::cross(b - a, cc - a);
    total += 0.5 * geometry::norm(n);
    cumulative[i] = total;
    normal[i] = geometry::normalized(n);
  }
  SurfaceSamples s;
  s.points = at::empty({count, 3}, at::kFloat);
  s.normals = at::empty({count, 3}, at::kFloat);
  s.colors = at::empty({count, 3}, at::kFloat);
  s.faces = at::empty({count}, at::kLong);
  float* P = s.points.data_ptr<float>();
  float* N = s.normals.data_ptr<float>();
  float* C = s.colors.data_ptr<float>();
  int64_t* S = s.faces.data_ptr<int64_t>();
  Rng rng(seed);
  for (int64_t k = 0; k < count; ++k) {
    const double u = rng.uniform(0, total), r1 = rng.uniform(), r2 = rng.uniform();
    const int64_t face = std::min<int64_t>(
        F - 1, std::lower_bound(cumulative.begin(), cumulative.end(), u) - cumulative.begin());
    const double sq = std::sqrt(r1);
    const double w[3] = {1 - sq, sq * (1 - r2), sq * r2};
    for (int d = 0; d < 3; ++d) {
      double p = 0, col = 0;
      for (int j = 0; j < 3; ++j) {
        p += w[j] * pv[3 * pf[3 * face + j] + d];
        col += w[j] * pc[3 * pf[3 * face + j] + d];
      }
      P[3 * k + d] = static_cast<float>(p);
      C[3 * k + d] = static_cast<float>(col);
    }
    N[3 * k] = static_cast<float>(normal[face].x);
    N[3 * k + 1] = static_cast<float>(normal[face].y);
    N[3 * k + 2] = static_cast<float>(normal[face].z);
    S[k] = face;
  }
  return s;
}

at::Tensor visible_samples(const SurfaceSamples& samples, const std::vector<int64_t>& render_face,
                           const std::vector<geometry::Camera>& cameras,
                           const std::vector<ViewImages>& views, double tolerance) {
  const int64_t N = samples.points.size(0);
  at::Tensor keep = at::zeros({N}, at::kBool);
  bool* K = keep.data_ptr<bool>();
  const float* P = samples.points.data_ptr<float>();
  const int64_t* S = samples.faces.data_ptr<int64_t>();
  // The faces of the sampled surface: the depth tolerance (rasterisation and sampling jitter)
  // applies only where one of them is in front, not to an inner layer under another one.
  std::vector<uint8_t> own;
  for (const int64_t f : render_face) {
    if (f >= static_cast<int64_t>(own.size())) own.resize(f + 1, 0);
    own[f] = 1;
  }
  const auto is_own = [&](int64_t f) {
    return f >= 0 && f < static_cast<int64_t>(own.size()) && own[f];
  };
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    const geometry::Camera& cam = cameras[c];
    const float* depth = views[c].depth.data_ptr<float>();
    const int64_t* face = views[c].face_id.data_ptr<int64_t>();
    at::parallel_for(0, N, 4096, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        if (K[i]) continue;
        const Vec3 q = cam.project({P[3 * i], P[3 * i + 1], P[3 * i + 2]});
        if (!(q.z > 0)) continue;
        const int col = static_cast<int>(std::floor(q.x)), row = static_cast<int>(std::floor(q.y));
        if (col < 0 || row < 0 || col >= cam.width || row >= cam.height) continue;
        const int64_t pix = static_cast<int64_t>(row) * cam.width + col;
        if (face[pix] == render_face[S[i]] ||
            (is_own(face[pix]) && std::abs(depth[pix] - q.z) < tolerance)) {
          K[i] = true;
        }
      }
    });
  }
  return keep;
}

SurfaceSamples select_samples(const SurfaceSamples& s, const at::Tensor& keep) {
  const at::Tensor idx = keep.nonzero().view({-1});
  return {s.points.index_select(0, idx), s.normals.index_select(0, idx),
          s.colors.index_select(0, idx), s.faces.index_select(0, idx)};
}

void write_colored_mesh(const std::filesystem::path& path, const ColoredMesh& mesh) {
  io::MeshData data;
  data.vertices = mesh.mesh.vertices;
  data.faces = mesh.mesh.faces;
  data.colors = mesh.colors;
  io::write_ply_mesh(path, data);
}

void write_samples(const std::filesystem::path& path, const SurfaceSamples& samples) {
  io::MeshData data;
  data.vertices = samples.points;
  data.faces = at::zeros({0, 3}, at::kLong);
  data.normals = samples.normals;
  data.colors = samples.colors;
  io::write_ply_mesh(path, data);
}

}  // namespace dama::synth
