#pragma once
// Triangle meshes: vertices (V,3) float32, faces (F,3) int64, counter-clockwise seen from
// outside (so face normals point outwards).
//
// Per-face and per-vertex quantities are libtorch ops (differentiable, any device); topology
// (adjacency, components) and smoothing are plain C++ on CPU tensors.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <functional>

namespace dama::geometry {

// ---- geometry (differentiable) -----------------------------------------------------------
// Unit face normals (F,3); a degenerate face gets a zero normal.
at::Tensor face_normals(const at::Tensor& vertices, const at::Tensor& faces);
// Face areas (F).
at::Tensor face_areas(const at::Tensor& vertices, const at::Tensor& faces);
// Face centroids (F,3).
at::Tensor face_centres(const at::Tensor& vertices, const at::Tensor& faces);
// Area-weighted unit vertex normals (V,3): the normalised sum of the incident faces'
// cross products. Vertices without faces get a zero normal.
at::Tensor vertex_normals(const at::Tensor& vertices, const at::Tensor& faces);

// Per-face frames (REFERENCE.md §G): R = [t, n × t, n] with t along v1 − v0 and n the face
// normal; scales are half the face's bounding-box extents in (t, n × t).
struct FaceFrames {
  at::Tensor centres;    // (F,3) float32 centroids
  at::Tensor rotations;  // (F,3,3) columns t, b = n × t, n
  at::Tensor quats;      // (F,4) (w,x,y,z) of `rotations`
  at::Tensor scales;     // (F,2)
};
FaceFrames face_frames(const at::Tensor& vertices, const at::Tensor& faces);

// ---- topology ----------------------------------------------------------------------------
// Undirected edges of a triangle mesh.
struct EdgeTopology {
  at::Tensor edges;            // (E,2) int64 vertex pairs, a < b, sorted
  at::Tensor face_edges;       // (F,3) int64: edge id of the face's side (v_k, v_{k+1 mod 3})
  at::Tensor edge_face_count;  // (E) int64 number of faces on each edge
};
EdgeTopology edge_topology(const at::Tensor& faces);

// Faces sharing an edge, as CSR: neighbours of face f are neighbours[offsets[f] .. offsets[f+1]).
struct FaceAdjacency {
  at::Tensor offsets;     // (F+1) int64
  at::Tensor neighbours;  // (N) int64
  int64_t num_faces() const { return offsets.numel() - 1; }
  at::Tensor pairs() const;  // (P,2) int64 unordered pairs f < g, each once
};
FaceAdjacency face_adjacency(const at::Tensor& faces);

// Vertices sharing an edge, as CSR (sorted, unique).
struct VertexAdjacency {
  at::Tensor offsets;     // (V+1) int64
  at::Tensor neighbours;  // (N) int64
};
VertexAdjacency vertex_adjacency(const at::Tensor& faces, int64_t num_vertices);

// Connected components of faces: two edge-adjacent faces f, g join when connect(f, g).
struct Components {
  at::Tensor ids;    // (F) int64 component id, numbered in order of each component's first face
  at::Tensor sizes;  // (count) int64 faces per component
  int64_t count = 0;
};
Components face_components(const FaceAdjacency& adjacency,
                           const std::function<bool(int64_t, int64_t)>& connect);
// Components of edge-connected faces (no predicate).
Components face_components(const FaceAdjacency& adjacency);
// Components of edge-connected faces with equal labels; labels: (F) integer tensor.
Components face_components_by_label(const FaceAdjacency& adjacency, const at::Tensor& labels);

// ---- smoothing ---------------------------------------------------------------------------
// Uniform-weight Laplacian smoothing, v ← v + λ (mean of neighbours − v), `iterations` times.
// mask: optional (V) bool; only vertices where it is true move. Returns new (V,3) float32.
at::Tensor laplacian_smooth(const at::Tensor& vertices, const at::Tensor& faces, int iterations,
                            double lambda = 0.5, const at::Tensor& mask = {});
// Taubin λ|μ smoothing (alternating shrink and inflate steps; little volume loss).
at::Tensor taubin_smooth(const at::Tensor& vertices, const at::Tensor& faces, int iterations,
                         double lambda = 0.5, double mu = -0.53, const at::Tensor& mask = {});

// ---- a mesh value type -------------------------------------------------------------------
struct TriMesh {
  at::Tensor vertices;  // (V,3) float32
  at::Tensor faces;     // (F,3) int64

  int64_t num_vertices() const { return vertices.size(0); }
  int64_t num_faces() const { return faces.size(0); }
  at::Tensor face_normals() const { return geometry::face_normals(vertices, faces); }
  at::Tensor vertex_normals() const { return geometry::vertex_normals(vertices, faces); }
  at::Tensor face_areas() const { return geometry::face_areas(vertices, faces); }
  at::Tensor face_centres() const { return geometry::face_centres(vertices, faces); }
  FaceFrames face_frames() const { return geometry::face_frames(vertices, faces); }
  FaceAdjacency face_adjacency() const { return geometry::face_adjacency(faces); }
  double surface_area() const;
  double volume() const;  // signed volume enclosed (positive for a closed outward mesh)
};

// Signed enclosed volume of a closed mesh (divergence theorem; positive when outward).
double mesh_volume(const at::Tensor& vertices, const at::Tensor& faces);

}  // namespace dama::geometry
