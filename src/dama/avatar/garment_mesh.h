#pragma once
// Simulation-ready garment meshes from a layered avatar (REFERENCE.md §C and §G "Garment mesh"):
// the fine body faces a layer's Gaussians sit on (the body's connectivity), each vertex moved to
// the mean of the Gaussian means on its incident faces, Laplacian-smoothed, slightly inflated
// along its normals and coloured by the Gaussians.
//
// Each mesh is then checked, and repaired where needed, against the posed body and the meshes of
// the layers below it:
//   body:        exact signed distance of the vertices to the (closed) coarse body;
//   lower layer: exact signed distance to the lower mesh's closed "occupied shell" (its surface,
//                a base patch just under the body reversed, and a wall along its boundary), so
//                points between the body and the lower garment count as inside (signed distance
//                to the open lower surface itself would have no meaningful sign);
//   both:        triangle–triangle crossings (with the body, with the lower garment's surface).
// A vertex closer than min_clearance (or inside), or on a crossing triangle, is pushed outward
// along the body's vertex normal, and the checks repeat for a few rounds. What still fails after
// the last round is reported (and logged as a warning), never hidden.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <string>
#include <vector>

#include "dama/avatar/layered_avatar.h"
#include "dama/body/body_params.h"
#include "dama/geometry/trimesh.h"
#include "dama/io/gltf.h"
#include "dama/model/body_rig.h"

namespace dama::avatar {

struct GarmentMeshOptions {
  int smoothing_iterations = 3;
  double smoothing_lambda = 0.5;
  double inflation = 0.002;       // m, along the smoothed mesh's vertex normals
  double min_clearance = 0.0005;  // m, to the body and to the layers below
  int repair_rounds = 8;          // 0: check only
};

// One mesh against one collider (the body or a lower layer's mesh), in metres.
struct ClearanceCheck {
  std::string name;         // "body" or the lower layer's name
  double min_distance = 0;  // smallest signed distance of the mesh's vertices (see above)
  int64_t inside = 0;       // vertices with distance < 0
  int64_t too_close = 0;    // vertices with distance < min_clearance, inside ones included
  int64_t crossings = 0;    // crossing triangle pairs
  bool ok() const { return too_close == 0 && crossings == 0; }
};

struct GarmentMesh {
  std::string name;        // the layer's name
  int label = 0;           // core/labels.h id
  at::Tensor vertices;     // (V,3) float32
  at::Tensor faces;        // (F,3) int64 into vertices, oriented like the body (outwards)
  at::Tensor normals;      // (V,3) float32 unit vertex normals
  at::Tensor colors;       // (V,3) float32 in [0,1], mean colour of the same Gaussians
  at::Tensor body_vertex;  // (V) int64 fine-body vertex of each vertex (its skinning weights)
  at::Tensor body_face;    // (F) int64 fine-body face of each face

  // Filled by extract_garment_mesh, after the repair.
  ClearanceCheck body;
  std::vector<ClearanceCheck> lower;  // one per mesh it was checked against, bottom first
  int64_t self_crossings = 0;         // own triangle pairs that cross (reported, not repaired)
  int64_t moved_vertices = 0;         // vertices the repair moved
  int repair_rounds = 0;              // rounds that moved something
  double max_move = 0;                // m, the largest distance the repair moved a vertex
  bool ok() const;                    // body and every lower check pass
};

// The layer's surface without checks: vertices, faces, normals, colours, body_vertex, body_face.
// surface: the fine posed body the Gaussians are anchored to.
GarmentMesh garment_surface(const model::AnchoredGaussians& gaussians,
                            const model::AnchorSurface& surface, const GarmentMeshOptions& options);

// The closed occupied shell of a mesh over the fine posed body: (2V) vertices, its faces, a base
// patch reversed and two triangles per boundary edge. The base vertex of each vertex lies on its
// body vertex's normal ray, kShellDepth below the body or below the mesh vertex's own height
// where that dips into the body, so the shell never turns inside out.
constexpr double kShellDepth = 0.001;  // m
geometry::TriMesh garment_shell(const GarmentMesh& mesh, const model::AnchorSurface& body);

// Layer `layer_index` of the avatar on the posed rig, checked and repaired against the posed
// coarse body and against `lower` (meshes of layers below it, extracted on the same pose).
// Throws dama::Error for an index out of range or a layer without Gaussians.
GarmentMesh extract_garment_mesh(const LayeredAvatar& avatar, int layer_index,
                                 const model::PosedRig& posed, const model::BodyRig& rig,
                                 const GarmentMeshOptions& options,
                                 const std::vector<GarmentMesh>& lower = {});

// The given layers in stacking order (bottom first), each checked against those before it.
std::vector<GarmentMesh> extract_garment_meshes(const LayeredAvatar& avatar,
                                                std::vector<int> layer_indices,
                                                const model::PosedRig& posed,
                                                const model::BodyRig& rig,
                                                const GarmentMeshOptions& options);

// Layer indices for names; empty names: every layer except skin and hair (the body-conforming
// garments). Throws dama::Error("--layers", ...) naming an unknown layer.
std::vector<int> garment_layer_indices(const LayeredAvatar& avatar,
                                       const std::vector<std::string>& names);

// A mesh extracted at the bind pose (on `bind`, the rig posed at body::canonical_params) as a
// skinned mesh for io::write_glb: each vertex takes the four largest fine-body skinning weights of
// its body vertex, renormalised; the joints are the body's, at their bind-pose transforms.
io::SkinnedMesh skinned_garment(const GarmentMesh& mesh, const model::BodyRig& rig,
                                const model::PosedRig& bind);

// Re-runs the checks of a finished mesh (e.g. after editing it): body and lower checks filled in.
void check_garment_mesh(GarmentMesh& mesh, const model::PosedRig& posed, const model::BodyRig& rig,
                        const std::vector<GarmentMesh>& lower, double min_clearance);

}  // namespace dama::avatar
