#pragma once
// Turning garment regions into non-intersecting layered meshes, and checking that they are.
//
// A garment vertex sits at its offset d from the body in the sense of the exact distance field:
// it starts at x + d·n (x its body vertex, n the smoothed normal) and is projected onto the level
// set {p : dist(p, body) = d}. Level sets of one distance field never cross, so layers with
// larger offsets lie outside layers with smaller ones, and narrow creases (clefts, armpits,
// the crotch) are bridged instead of followed. Offsets are ordered in stacking order (each
// garment at least a gap above every inner one where they overlap), concavities are bridged,
// and any vertex a check still flags gets its offset raised until the checks pass.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <string>
#include <vector>

#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/trimesh.h"
#include "dama/synth/body_frame.h"
#include "dama/synth/regions.h"

namespace dama::synth {

struct GarmentMesh {
  GarmentSpec spec;
  geometry::TriMesh mesh;                  // posed: vertices (Vg,3) float32, faces (Fg,3) int64
  std::vector<int64_t> base_vertex;        // (Vg) refined body vertex each vertex comes from
  std::vector<geometry::Vec3> base_point;  // (Vg) the body point under it (snapped boundaries)
  std::vector<int64_t> base_face;          // (Fg) refined body face under each face
  std::vector<float> offset;               // (Vg) distance to the body it was placed at (m)
  int label() const { return spec.label(); }
};

// Raises offsets where the displaced surface would follow a concavity: each of `iterations`
// rounds lifts a vertex to where the mean of its neighbours' displaced positions projects onto
// its normal ray, by at most max_raise over the start. Offsets only grow.
void bridge_concavities(const BodyFrame& body, GarmentRegion& region, int iterations,
                        double max_raise);

// In stacking order (regions[0] innermost): raises each garment's offsets to at least `gap`
// above every inner garment on their overlap dilated by `rings` vertex rings, then bridges its
// concavities. Offsets only grow, so the ordering survives.
void enforce_ordering(const BodyFrame& body, std::vector<GarmentRegion>& regions, double gap,
                      int rings = 3, int bridge_iterations = 20);

// Free clearance along the normal field at each needed vertex (0 elsewhere): the ray length
// t ≤ max_length (stepping by `step`) after which the distance to the body starts to decrease,
// i.e. the ray has passed the middle between this body part and another one.
std::vector<float> normal_clearance(const BodyFrame& body, const geometry::MeshDistance& distance,
                                    const std::vector<std::uint8_t>& needed, double max_length,
                                    double step);

// The garment mesh of a region: vertex v at x + d·n, d = offset·scale[x] (scale empty: 1), then
// `projection_iterations` projections onto the body distance level set of d (0: stay on the
// normal ray). body_distance: exact distance to the posed body.
GarmentMesh build_garment_mesh(const BodyFrame& body, const geometry::MeshDistance& body_distance,
                               const GarmentRegion& region, const std::vector<float>& scale,
                               int projection_iterations = 0);

// The closed "occupied shell" of a garment: its surface, the body patch under it (reversed) and a
// wall along its boundary, so that points between the body and the garment are inside.
geometry::TriMesh garment_shell(const BodyFrame& body, const GarmentMesh& garment);

struct LayeringCheck {
  double min_gap = 0;  // required clearance (m)
  struct Layer {
    std::string name;
    double min_body_distance = 0;  // min exact signed distance of its vertices to the body
    int64_t too_close = 0;         // vertices below min_gap
    int64_t self_crossings = 0;    // its own triangle pairs that cross (folds in deep creases)
  };
  struct Pair {
    std::string inner, outer;
    double min_distance = 0;  // min signed distance of the outer's vertices to the inner's shell
                              // (or a lower bound of it when their bounding boxes are apart)
    int64_t too_close = 0;
    int64_t crossings = 0;  // triangle pairs of the two garments that cross
  };
  std::vector<Layer> layers;
  std::vector<Pair> pairs;
  int64_t body_crossings = 0;  // garment triangles crossing body triangles
  // Per garment, per garment vertex: the vertex is too close to the body or to an inner layer,
  // or on a triangle crossing the body or an inner layer.
  std::vector<std::vector<std::uint8_t>> bad;

  bool ok() const;  // no failure of (1)–(3) below; self-crossings are reported, not failures
  std::string summary() const;
};

// Exact checks: (1) every garment vertex has signed distance ≥ min_gap to the posed body;
// (2) for every pair in stacking order, every vertex of the outer garment has signed distance
// ≥ min_gap to the inner garment's shell (it is outside the space the inner layer occupies);
// (3) no garment triangle crosses a body triangle or a triangle of another garment.
LayeringCheck check_layering(const BodyFrame& body, const geometry::MeshDistance& body_distance,
                             const at::Tensor& body_vertices, const at::Tensor& body_faces,
                             const std::vector<GarmentMesh>& garments, double min_gap);

}  // namespace dama::synth
