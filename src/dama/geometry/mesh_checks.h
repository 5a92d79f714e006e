#pragma once
// Mesh validity and quality: manifoldness / watertightness, triangle angles, self-intersection.
// vertices: (V,3) float32/float64; faces: (F,3) int64.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <string>

namespace dama::geometry {

struct TopologyReport {
  int64_t num_vertices = 0;
  int64_t num_faces = 0;
  int64_t num_edges = 0;
  int64_t boundary_edges = 0;         // edges with exactly one face
  int64_t non_manifold_edges = 0;     // edges with more than two faces
  int64_t inconsistent_edges = 0;     // two-face edges traversed in the same direction by both
  int64_t non_manifold_vertices = 0;  // vertices whose faces form more than one fan
  int64_t unreferenced_vertices = 0;
  int64_t degenerate_faces = 0;      // a repeated vertex index or zero area
  int64_t components = 0;            // edge-connected face components
  int64_t euler_characteristic = 0;  // V − E + F over referenced vertices

  bool closed() const { return boundary_edges == 0; }
  bool manifold() const { return non_manifold_edges == 0 && non_manifold_vertices == 0; }
  bool oriented() const { return inconsistent_edges == 0; }
  // Closed, manifold, consistently oriented, no degenerate faces.
  bool watertight() const { return closed() && manifold() && oriented() && degenerate_faces == 0; }
  // Genus of a watertight mesh (sum over components): (2·components − χ) / 2.
  int64_t genus() const { return (2 * components - euler_characteristic) / 2; }
  std::string summary() const;
};
TopologyReport check_topology(const at::Tensor& vertices, const at::Tensor& faces);

// Smallest interior angle of each face, in degrees: (F) float32.
at::Tensor face_min_angles(const at::Tensor& vertices, const at::Tensor& faces);

struct TriangleQuality {
  double min_angle_deg = 0;       // smallest angle of the whole mesh
  double p01_min_angle_deg = 0;   // 1st percentile of per-face minimum angles
  double mean_min_angle_deg = 0;  // mean of per-face minimum angles
  double fraction_min_angle_ge_15 = 0;
  double min_edge = 0, mean_edge = 0, max_edge = 0;  // edge lengths
  std::string summary() const;
};
TriangleQuality triangle_quality(const at::Tensor& vertices, const at::Tensor& faces);

// Pairs of faces that cross each other. Faces sharing an edge never count (unless folded
// flat onto each other); faces sharing one vertex count when one crosses the other away from
// that vertex. Exact contact and coplanar overlap of disjoint faces are not reported.
struct SelfIntersections {
  int64_t count = 0;
  at::Tensor pairs;  // (min(count, max_pairs), 2) int64 face ids
};
SelfIntersections find_self_intersections(const at::Tensor& vertices, const at::Tensor& faces,
                                          int64_t max_pairs = 1000);

}  // namespace dama::geometry
