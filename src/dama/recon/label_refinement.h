#pragma once
// Stage 2 of DAMA: topology-aware label refinement on the body's face graph.
// Faces with equal labels form connected components over edge adjacency; a component whose area
// is below a threshold takes the most common label among the faces bordering it. The smallest
// such component is relabelled first, one at a time, and components are recomputed until none is
// left (the authors' procedure). Plain C++ on plain arrays.
#include <cstdint>
#include <vector>

namespace dama::recon {

// Edge adjacency of faces in CSR form: the neighbours of face f are
// neighbours[offsets[f] .. offsets[f+1]).
struct FaceGraph {
  std::vector<std::int64_t> offsets;     // (F+1)
  std::vector<std::int64_t> neighbours;  // (offsets[F])
  std::int64_t num_faces() const { return static_cast<std::int64_t>(offsets.size()) - 1; }
};

struct LabelRefinementStats {
  int components_before = 0;
  int components_after = 0;
  int relabelled_components = 0;
  std::int64_t relabelled_faces = 0;
};

// labels: (F) label ids, modified in place; areas: (F) face areas; min_area: components with a
// total area strictly below it are relabelled. Components with no bordering face are kept.
LabelRefinementStats refine_labels(const FaceGraph& graph, const std::vector<double>& areas,
                                   double min_area, std::vector<std::int64_t>& labels);

// Connected components of equal-label faces: component id per face (0..count-1), in order of
// each component's lowest face index.
std::vector<std::int64_t> label_components(const FaceGraph& graph,
                                           const std::vector<std::int64_t>& labels, int* count);

}  // namespace dama::recon
