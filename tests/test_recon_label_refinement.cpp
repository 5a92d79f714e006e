#include <gtest/gtest.h>

#include "dama/recon/label_refinement.h"

using dama::recon::FaceGraph;
using dama::recon::refine_labels;

namespace {

FaceGraph graph_from_edges(int n, const std::vector<std::pair<int, int>>& edges) {
  std::vector<std::vector<std::int64_t>> adj(n);
  for (auto [a, b] : edges) {
    adj[a].push_back(b);
    adj[b].push_back(a);
  }
  FaceGraph g;
  g.offsets.push_back(0);
  for (const auto& list : adj) {
    g.neighbours.insert(g.neighbours.end(), list.begin(), list.end());
    g.offsets.push_back(static_cast<std::int64_t>(g.neighbours.size()));
  }
  return g;
}

FaceGraph path(int n) {
  std::vector<std::pair<int, int>> e;
  for (int i = 0; i + 1 < n; ++i) e.emplace_back(i, i + 1);
  return graph_from_edges(n, e);
}

FaceGraph grid(int rows, int cols) {
  std::vector<std::pair<int, int>> e;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      if (c + 1 < cols) e.emplace_back(r * cols + c, r * cols + c + 1);
      if (r + 1 < rows) e.emplace_back(r * cols + c, (r + 1) * cols + c);
    }
  }
  return graph_from_edges(rows * cols, e);
}

}  // namespace

TEST(LabelRefinement, SmallIslandTakesItsNeighboursLabelLargeOneStays) {
  std::vector<std::int64_t> labels = {1, 1, 1, 2, 1, 1, 1, 1, 3, 3};
  const auto stats = refine_labels(path(10), std::vector<double>(10, 1.0), 1.5, labels);
  EXPECT_EQ(labels, (std::vector<std::int64_t>{1, 1, 1, 1, 1, 1, 1, 1, 3, 3}));
  EXPECT_EQ(stats.components_before, 4);
  EXPECT_EQ(stats.components_after, 2);
  EXPECT_EQ(stats.relabelled_components, 1);
  EXPECT_EQ(stats.relabelled_faces, 1);
}

TEST(LabelRefinement, SmallestComponentFirstAndTiesGoToSmallerLabel) {
  // Component {3} (area 0.5) borders labels 1 and 3 once each → 1; then {4,5} (0.8) borders 1, 1.
  std::vector<std::int64_t> labels = {1, 1, 1, 2, 3, 3, 1, 1, 1};
  std::vector<double> areas = {1, 1, 1, 0.5, 0.4, 0.4, 1, 1, 1};
  const auto stats = refine_labels(path(9), areas, 1.0, labels);
  EXPECT_EQ(labels, std::vector<std::int64_t>(9, 1));
  EXPECT_EQ(stats.relabelled_components, 2);
}

TEST(LabelRefinement, OrderMattersLargerFirstWouldDiffer) {
  // {4,5} (area 0.6) goes before {0..3} (area 1.2): it borders labels 2 and 1 → 1 (tie, smaller
  // id); then {0..3} borders only label 1 → 1. Largest-first would have turned {0..3} into 3 and
  // kept it.
  std::vector<std::int64_t> labels = {2, 2, 2, 2, 3, 3, 1, 1, 1};
  std::vector<double> areas = {0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 1, 1, 1};
  refine_labels(path(9), areas, 1.25, labels);
  EXPECT_EQ(labels, std::vector<std::int64_t>(9, 1));
}

TEST(LabelRefinement, RepeatsUntilNoSmallComponentIsLeft) {
  std::vector<std::int64_t> labels = {1, 1, 1, 2, 3, 2, 1, 1, 1};
  const auto stats = refine_labels(path(9), std::vector<double>(9, 1.0), 2.5, labels);
  EXPECT_EQ(labels, std::vector<std::int64_t>(9, 1));
  EXPECT_EQ(stats.relabelled_components, 3);
}

TEST(LabelRefinement, GridIslandsAndPatches) {
  // 6x6 grid of unit faces, label 5 everywhere, a single-face island of 4 at (2,2), a 2x2 patch of
  // 6 in the corner (area 4) and a 1x2 patch of 6 at (4,3)-(4,4) (area 2). Threshold 3.
  std::vector<std::int64_t> labels(36, 5);
  labels[2 * 6 + 2] = 4;
  for (int r : {0, 1}) {
    for (int c : {4, 5}) labels[r * 6 + c] = 6;
  }
  labels[4 * 6 + 3] = 6;
  labels[4 * 6 + 4] = 6;
  std::vector<std::int64_t> expected(36, 5);
  for (int r : {0, 1}) {
    for (int c : {4, 5}) expected[r * 6 + c] = 6;
  }
  refine_labels(grid(6, 6), std::vector<double>(36, 1.0), 3.0, labels);
  EXPECT_EQ(labels, expected);
}

TEST(LabelRefinement, ComponentWithoutBorderIsKept) {
  std::vector<std::int64_t> labels = {2, 2, 2, 4};
  // Faces 0-2 form a graph piece of their own; face 3 is isolated.
  const auto g = graph_from_edges(4, {{0, 1}, {1, 2}});
  refine_labels(g, std::vector<double>(4, 1.0), 10.0, labels);
  EXPECT_EQ(labels, (std::vector<std::int64_t>{2, 2, 2, 4}));
}

TEST(LabelRefinement, ComponentsAreLabelledInFaceOrder) {
  int count = 0;
  const auto comp = dama::recon::label_components(path(6), {1, 1, 2, 2, 1, 3}, &count);
  EXPECT_EQ(count, 4);
  EXPECT_EQ(comp, (std::vector<std::int64_t>{0, 0, 1, 1, 2, 3}));
}
