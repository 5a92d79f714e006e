#include "dama/recon/label_refinement.h"

#include <algorithm>
#include <limits>
#include <map>

#include "dama/core/error.h"

namespace dama::recon {
namespace {

struct Component {
  double area = 0;
  std::int64_t first_face = 0;
};

std::vector<Component> summarise(const std::vector<std::int64_t>& comp, int count,
                                 const std::vector<double>& areas) {
  std::vector<Component> out(count);
  std::vector<bool> seen(count, false);
  for (std::size_t f = 0; f < comp.size(); ++f) {
    Component& c = out[comp[f]];
    c.area += areas[f];
    if (!seen[comp[f]]) {
      seen[comp[f]] = true;
      c.first_face = static_cast<std::int64_t>(f);
    }
  }
  return out;
}

// Collects the faces of the component containing `start` (breadth-first).
std::vector<std::int64_t> component_faces(const FaceGraph& g, const std::vector<std::int64_t>& comp,
                                          std::int64_t start) {
  std::vector<std::int64_t> faces{start};
  std::vector<bool> in(comp.size(), false);
  in[start] = true;
  for (std::size_t i = 0; i < faces.size(); ++i) {
    const std::int64_t f = faces[i];
    for (std::int64_t e = g.offsets[f]; e < g.offsets[f + 1]; ++e) {
      const std::int64_t n = g.neighbours[e];
      if (!in[n] && comp[n] == comp[start]) {
        in[n] = true;
        faces.push_back(n);
      }
    }
  }
  return faces;
}

// The most common label among faces bordering `faces` (each bordering face counted once);
// ties go to the smaller label id. Returns −1 when nothing borders the component.
std::int64_t border_majority(const FaceGraph& g, const std::vector<std::int64_t>& comp,
                             const std::vector<std::int64_t>& faces,
                             const std::vector<std::int64_t>& labels) {
  const std::int64_t own = comp[faces.front()];
  std::vector<std::int64_t> border;
  for (std::int64_t f : faces) {
    for (std::int64_t e = g.offsets[f]; e < g.offsets[f + 1]; ++e) {
      if (comp[g.neighbours[e]] != own) border.push_back(g.neighbours[e]);
    }
  }
  std::sort(border.begin(), border.end());
  border.erase(std::unique(border.begin(), border.end()), border.end());
  std::map<std::int64_t, int> votes;
  for (std::int64_t f : border) ++votes[labels[f]];
  std::int64_t best = -1;
  int best_votes = 0;
  for (const auto& [label, n] : votes) {
    if (n > best_votes) {
      best = label;
      best_votes = n;
    }
  }
  return best;
}

}  // namespace

std::vector<std::int64_t> label_components(const FaceGraph& g,
                                           const std::vector<std::int64_t>& labels, int* count) {
  const std::int64_t nf = g.num_faces();
  std::vector<std::int64_t> comp(nf, -1);
  std::vector<std::int64_t> stack;
  int next = 0;
  for (std::int64_t s = 0; s < nf; ++s) {
    if (comp[s] >= 0) continue;
    comp[s] = next;
    stack.assign(1, s);
    while (!stack.empty()) {
      const std::int64_t f = stack.back();
      stack.pop_back();
      for (std::int64_t e = g.offsets[f]; e < g.offsets[f + 1]; ++e) {
        const std::int64_t n = g.neighbours[e];
        if (comp[n] < 0 && labels[n] == labels[f]) {
          comp[n] = next;
          stack.push_back(n);
        }
      }
    }
    ++next;
  }
  if (count) *count = next;
  return comp;
}

LabelRefinementStats refine_labels(const FaceGraph& graph, const std::vector<double>& areas,
                                   double min_area, std::vector<std::int64_t>& labels) {
  const std::int64_t nf = graph.num_faces();
  require(nf >= 0 && static_cast<std::int64_t>(labels.size()) == nf &&
              static_cast<std::int64_t>(areas.size()) == nf,
          "refine_labels", "labels, areas and the face graph disagree on the face count");
  LabelRefinementStats stats;
  std::vector<std::int64_t> unrelabellable;
  while (true) {
    int count = 0;
    const auto comp = label_components(graph, labels, &count);
    if (stats.relabelled_components == 0 && unrelabellable.empty()) stats.components_before = count;
    stats.components_after = count;
    const auto summary = summarise(comp, count, areas);
    int smallest = -1;
    for (int c = 0; c < count; ++c) {
      if (summary[c].area >= min_area) continue;
      if (std::find(unrelabellable.begin(), unrelabellable.end(), summary[c].first_face) !=
          unrelabellable.end()) {
        continue;
      }
      if (smallest < 0 || summary[c].area < summary[smallest].area) smallest = c;
    }
    if (smallest < 0) break;
    const auto faces = component_faces(graph, comp, summary[smallest].first_face);
    const std::int64_t label = border_majority(graph, comp, faces, labels);
    if (label < 0) {
      unrelabellable.push_back(summary[smallest].first_face);
      continue;
    }
    for (std::int64_t f : faces) labels[f] = label;
    ++stats.relabelled_components;
    stats.relabelled_faces += static_cast<std::int64_t>(faces.size());
  }
  return stats;
}

}  // namespace dama::recon
