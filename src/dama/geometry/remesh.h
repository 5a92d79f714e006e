#pragma once
// Isotropic remeshing of a closed manifold triangle mesh onto a known surface (Botsch &
// Kobbelt 2004): split long edges, collapse short ones, flip towards valence 6, relax
// tangentially, project back onto the surface; then angle-improving (Delaunay) flips and
// relaxation without topology changes. Plain C++, double precision.
#include <functional>

#include "dama/geometry/isosurface.h"
#include "dama/geometry/vec.h"

namespace dama::geometry {

struct RemeshOptions {
  std::function<double(Vec3)> target_length;  // desired edge length at a point (> 0)
  std::function<Vec3(Vec3)> project;          // nearest point on the surface (or close to it)
  int iterations = 8;                         // split/collapse/flip/relax rounds
  int polish_iterations = 6;                  // Delaunay flip + relax rounds at the end
  double relax = 0.6;                         // tangential relaxation step in (0, 1]
  int max_valence = 9;                        // collapses never create a larger valence
};

struct RemeshStats {
  int64_t splits = 0, collapses = 0, flips = 0;
};

// The input must be closed, edge-manifold and consistently oriented; so is the output.
PlainTriMesh remesh_isotropic(const PlainTriMesh& mesh, const RemeshOptions& options,
                              RemeshStats* stats = nullptr);

}  // namespace dama::geometry
