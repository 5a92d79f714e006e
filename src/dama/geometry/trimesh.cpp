#include "dama/geometry/trimesh.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <numeric>
#include <utility>
#include <vector>

#include "dama/geometry/rotation.h"
#include "dama/geometry/small_vectors.h"

namespace dama::geometry {
namespace {

at::Tensor cpu_faces(const at::Tensor& faces) {
  return faces.to(at::kCPU, at::kLong).contiguous();
}

at::Tensor corner(const at::Tensor& vertices, const at::Tensor& faces, int64_t k) {
  return vertices.index_select(0, faces.select(1, k));
}

at::Tensor from_vector(const std::vector<int64_t>& v) {
  return at::tensor(v, at::TensorOptions().dtype(at::kLong)).clone();
}

at::Tensor safe_normalize(const at::Tensor& v) {
  return unit_vectors(v, 1e-20);
}

}  // namespace

// ---- geometry ----------------------------------------------------------------------------

at::Tensor face_normals(const at::Tensor& vertices, const at::Tensor& faces) {
  const at::Tensor v0 = corner(vertices, faces, 0);
  const at::Tensor n =
      at::cross(corner(vertices, faces, 1) - v0, corner(vertices, faces, 2) - v0, -1);
  return safe_normalize(n);
}

at::Tensor face_areas(const at::Tensor& vertices, const at::Tensor& faces) {
  const at::Tensor v0 = corner(vertices, faces, 0);
  return 0.5 * at::cross(corner(vertices, faces, 1) - v0, corner(vertices, faces, 2) - v0, -1)
                   .norm(2, -1);
}

at::Tensor face_centres(const at::Tensor& vertices, const at::Tensor& faces) {
  return (corner(vertices, faces, 0) + corner(vertices, faces, 1) + corner(vertices, faces, 2)) /
         3.0;
}

at::Tensor vertex_normals(const at::Tensor& vertices, const at::Tensor& faces) {
  const at::Tensor v0 = corner(vertices, faces, 0);
  const at::Tensor n =
      at::cross(corner(vertices, faces, 1) - v0, corner(vertices, faces, 2) - v0, -1);
  at::Tensor acc = at::zeros_like(vertices);
  for (int64_t k = 0; k < 3; ++k) acc = acc.index_add(0, faces.select(1, k), n);
  return safe_normalize(acc);
}

FaceFrames face_frames(const at::Tensor& vertices, const at::Tensor& faces) {
  const at::Tensor v0 = corner(vertices, faces, 0);
  const at::Tensor v1 = corner(vertices, faces, 1);
  const at::Tensor v2 = corner(vertices, faces, 2);
  FaceFrames out;
  out.centres = (v0 + v1 + v2) / 3.0;
  const at::Tensor t = safe_normalize(v1 - v0);
  const at::Tensor n = safe_normalize(at::cross(v1 - v0, v2 - v0, -1));
  const at::Tensor b = at::cross(n, t, -1);
  out.rotations = at::stack({t, b, n}, -1);  // columns
  out.quats = matrix_to_quat(out.rotations);
  const at::Tensor rel = at::stack({v0, v1, v2}, 1) - out.centres.unsqueeze(1);  // (F,3,3)
  const at::Tensor u = (rel * t.unsqueeze(1)).sum(-1);                           // (F,3)
  const at::Tensor w = (rel * b.unsqueeze(1)).sum(-1);
  out.scales = 0.5 * at::stack({std::get<0>(u.max(1)) - std::get<0>(u.min(1)),
                                std::get<0>(w.max(1)) - std::get<0>(w.min(1))},
                               -1);
  return out;
}

double mesh_volume(const at::Tensor& vertices, const at::Tensor& faces) {
  const at::Tensor v = vertices.to(at::kCPU, at::kDouble);
  const at::Tensor f = cpu_faces(faces);
  const at::Tensor v0 = corner(v, f, 0), v1 = corner(v, f, 1), v2 = corner(v, f, 2);
  return (v0 * at::cross(v1, v2, -1)).sum().item<double>() / 6.0;
}

double TriMesh::surface_area() const {
  return geometry::face_areas(vertices.to(at::kDouble), faces).sum().item<double>();
}
double TriMesh::volume() const {
  return mesh_volume(vertices, faces);
}

// ---- topology ----------------------------------------------------------------------------

EdgeTopology edge_topology(const at::Tensor& faces_in) {
  const at::Tensor faces = cpu_faces(faces_in);
  const int64_t F = faces.size(0);
  const int64_t* f = faces.data_ptr<int64_t>();
  struct Side {
    int64_t a, b, slot;  // slot = face * 3 + k
  };
  std::vector<Side> sides(static_cast<size_t>(3 * F));
  for (int64_t i = 0; i < F; ++i) {
    for (int64_t k = 0; k < 3; ++k) {
      int64_t a = f[3 * i + k], b = f[3 * i + (k + 1) % 3];
      if (a > b) std::swap(a, b);
      sides[3 * i + k] = {a, b, 3 * i + k};
    }
  }
  std::sort(sides.begin(), sides.end(), [](const Side& x, const Side& y) {
    return x.a != y.a ? x.a < y.a : x.b != y.b ? x.b < y.b : x.slot < y.slot;
  });
  std::vector<int64_t> edges, counts, face_edges(static_cast<size_t>(3 * F));
  for (size_t i = 0; i < sides.size();) {
    size_t j = i;
    const int64_t id = static_cast<int64_t>(counts.size());
    while (j < sides.size() && sides[j].a == sides[i].a && sides[j].b == sides[i].b) {
      face_edges[sides[j].slot] = id;
      ++j;
    }
    edges.push_back(sides[i].a);
    edges.push_back(sides[i].b);
    counts.push_back(static_cast<int64_t>(j - i));
    i = j;
  }
  EdgeTopology out;
  out.edges = from_vector(edges).view({-1, 2});
  out.face_edges = from_vector(face_edges).view({F, 3});
  out.edge_face_count = from_vector(counts);
  return out;
}

FaceAdjacency face_adjacency(const at::Tensor& faces) {
  const EdgeTopology topo = edge_topology(faces);
  const int64_t F = topo.face_edges.size(0);
  const int64_t E = topo.edges.size(0);
  const int64_t* fe = topo.face_edges.data_ptr<int64_t>();
  // Faces of each edge (CSR over edges).
  std::vector<int64_t> edge_offsets(E + 1, 0);
  for (int64_t i = 0; i < 3 * F; ++i) ++edge_offsets[fe[i] + 1];
  std::partial_sum(edge_offsets.begin(), edge_offsets.end(), edge_offsets.begin());
  std::vector<int64_t> edge_faces(edge_offsets.back());
  std::vector<int64_t> fill(edge_offsets.begin(), edge_offsets.end() - 1);
  for (int64_t i = 0; i < 3 * F; ++i) edge_faces[fill[fe[i]]++] = i / 3;

  std::vector<std::vector<int64_t>> nb(static_cast<size_t>(F));
  for (int64_t e = 0; e < E; ++e) {
    for (int64_t x = edge_offsets[e]; x < edge_offsets[e + 1]; ++x) {
      for (int64_t y = edge_offsets[e]; y < edge_offsets[e + 1]; ++y) {
        if (x != y && edge_faces[x] != edge_faces[y]) nb[edge_faces[x]].push_back(edge_faces[y]);
      }
    }
  }
  std::vector<int64_t> offsets(F + 1, 0), flat;
  for (int64_t i = 0; i < F; ++i) {
    auto& list = nb[i];
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
    offsets[i + 1] = offsets[i] + static_cast<int64_t>(list.size());
    flat.insert(flat.end(), list.begin(), list.end());
  }
  return {from_vector(offsets), from_vector(flat)};
}

at::Tensor FaceAdjacency::pairs() const {
  const int64_t* off = offsets.data_ptr<int64_t>();
  const int64_t* nb = neighbours.data_ptr<int64_t>();
  std::vector<int64_t> out;
  for (int64_t f = 0; f < num_faces(); ++f) {
    for (int64_t x = off[f]; x < off[f + 1]; ++x) {
      if (f < nb[x]) {
        out.push_back(f);
        out.push_back(nb[x]);
      }
    }
  }
  return from_vector(out).view({-1, 2});
}

VertexAdjacency vertex_adjacency(const at::Tensor& faces_in, int64_t num_vertices) {
  const at::Tensor faces = cpu_faces(faces_in);
  const int64_t F = faces.size(0);
  const int64_t* f = faces.data_ptr<int64_t>();
  std::vector<std::vector<int64_t>> nb(static_cast<size_t>(num_vertices));
  for (int64_t i = 0; i < F; ++i) {
    for (int64_t k = 0; k < 3; ++k) {
      const int64_t a = f[3 * i + k], b = f[3 * i + (k + 1) % 3];
      nb[a].push_back(b);
      nb[b].push_back(a);
    }
  }
  std::vector<int64_t> offsets(num_vertices + 1, 0), flat;
  for (int64_t v = 0; v < num_vertices; ++v) {
    auto& list = nb[v];
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
    offsets[v + 1] = offsets[v] + static_cast<int64_t>(list.size());
    flat.insert(flat.end(), list.begin(), list.end());
  }
  return {from_vector(offsets), from_vector(flat)};
}

Components face_components(const FaceAdjacency& adjacency,
                           const std::function<bool(int64_t, int64_t)>& connect) {
  const int64_t F = adjacency.num_faces();
  const int64_t* off = adjacency.offsets.data_ptr<int64_t>();
  const int64_t* nb = adjacency.neighbours.data_ptr<int64_t>();
  std::vector<int64_t> ids(F, -1), sizes, stack;
  for (int64_t seed = 0; seed < F; ++seed) {
    if (ids[seed] >= 0) continue;
    const int64_t id = static_cast<int64_t>(sizes.size());
    int64_t size = 0;
    ids[seed] = id;
    stack.assign(1, seed);
    while (!stack.empty()) {
      const int64_t f = stack.back();
      stack.pop_back();
      ++size;
      for (int64_t x = off[f]; x < off[f + 1]; ++x) {
        const int64_t g = nb[x];
        if (ids[g] < 0 && (!connect || connect(f, g))) {
          ids[g] = id;
          stack.push_back(g);
        }
      }
    }
    sizes.push_back(size);
  }
  Components out;
  out.ids = from_vector(ids);
  out.sizes = from_vector(sizes);
  out.count = static_cast<int64_t>(sizes.size());
  return out;
}

Components face_components(const FaceAdjacency& adjacency) {
  return face_components(adjacency, nullptr);
}

Components face_components_by_label(const FaceAdjacency& adjacency, const at::Tensor& labels) {
  const at::Tensor l = labels.to(at::kCPU, at::kLong).contiguous();
  const int64_t* p = l.data_ptr<int64_t>();
  return face_components(adjacency, [p](int64_t f, int64_t g) { return p[f] == p[g]; });
}

// ---- smoothing ---------------------------------------------------------------------------
namespace {

// One Jacobi step v ← v + factor (mean of neighbours − v) on movable vertices.
void smooth_step(const std::vector<double>& in, std::vector<double>& out, const int64_t* off,
                 const int64_t* nb, const bool* movable, double factor) {
  const int64_t V = static_cast<int64_t>(in.size() / 3);
  at::parallel_for(0, V, 1024, [&](int64_t begin, int64_t end) {
    for (int64_t v = begin; v < end; ++v) {
      for (int c = 0; c < 3; ++c) out[3 * v + c] = in[3 * v + c];
      const int64_t n = off[v + 1] - off[v];
      if (n == 0 || (movable && !movable[v])) continue;
      double mean[3] = {0, 0, 0};
      for (int64_t x = off[v]; x < off[v + 1]; ++x) {
        for (int c = 0; c < 3; ++c) mean[c] += in[3 * nb[x] + c];
      }
      for (int c = 0; c < 3; ++c) {
        out[3 * v + c] += factor * (mean[c] / static_cast<double>(n) - in[3 * v + c]);
      }
    }
  });
}

at::Tensor smooth(const at::Tensor& vertices, const at::Tensor& faces, int iterations,
                  const std::vector<double>& factors, const at::Tensor& mask) {
  const at::Tensor vd = vertices.to(at::kCPU, at::kDouble).contiguous();
  const int64_t V = vd.size(0);
  const VertexAdjacency adj = vertex_adjacency(faces, V);
  std::vector<double> a(vd.data_ptr<double>(), vd.data_ptr<double>() + 3 * V), b(a.size());
  at::Tensor m;
  const bool* movable = nullptr;
  if (mask.defined()) {
    m = mask.to(at::kCPU, at::kBool).contiguous();
    movable = m.data_ptr<bool>();
  }
  for (int it = 0; it < iterations; ++it) {
    for (double factor : factors) {
      smooth_step(a, b, adj.offsets.data_ptr<int64_t>(), adj.neighbours.data_ptr<int64_t>(),
                  movable, factor);
      std::swap(a, b);
    }
  }
  return at::tensor(a, at::kDouble).view({V, 3}).to(vertices.scalar_type());
}

}  // namespace

at::Tensor laplacian_smooth(const at::Tensor& vertices, const at::Tensor& faces, int iterations,
                            double lambda, const at::Tensor& mask) {
  return smooth(vertices, faces, iterations, {lambda}, mask);
}

at::Tensor taubin_smooth(const at::Tensor& vertices, const at::Tensor& faces, int iterations,
                         double lambda, double mu, const at::Tensor& mask) {
  return smooth(vertices, faces, iterations, {lambda, mu}, mask);
}

}  // namespace dama::geometry
