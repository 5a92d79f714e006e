#include "dama/geometry/mesh_crossings.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <vector>

#include "dama/geometry/mesh_checks.h"

namespace dama::geometry {
namespace {

struct FaceBoxes {
  at::Tensor lo, hi;  // (F,3) float64
};

FaceBoxes face_boxes(const at::Tensor& vertices, const at::Tensor& faces) {
  const at::Tensor corners = vertices.index_select(0, faces.reshape({-1})).view({-1, 3, 3});
  return {corners.amin(1), corners.amax(1)};
}

// Ids (K) int64 of the faces whose boxes overlap the box [lo, hi] ((3) each).
at::Tensor faces_reaching(const FaceBoxes& boxes, const at::Tensor& lo, const at::Tensor& hi) {
  const at::Tensor keep = (boxes.lo <= hi).all(1).logical_and((boxes.hi >= lo).all(1));
  return keep.nonzero().reshape({-1});
}

}  // namespace

Crossings find_crossings(const at::Tensor& vertices_a, const at::Tensor& faces_a,
                         const at::Tensor& vertices_b, const at::Tensor& faces_b,
                         int64_t max_pairs) {
  Crossings out;
  out.pairs = at::empty({0, 2}, at::kLong);
  if (faces_a.size(0) == 0 || faces_b.size(0) == 0) return out;
  const at::Tensor va = vertices_a.to(at::kCPU, at::kDouble).contiguous();
  const at::Tensor vb = vertices_b.to(at::kCPU, at::kDouble).contiguous();
  const at::Tensor fa = faces_a.to(at::kCPU, at::kLong).contiguous();
  const at::Tensor fb = faces_b.to(at::kCPU, at::kLong).contiguous();
  const FaceBoxes ba = face_boxes(va, fa), bb = face_boxes(vb, fb);
  const at::Tensor ia = faces_reaching(ba, bb.lo.amin(0), bb.hi.amax(0));
  const at::Tensor ib = faces_reaching(bb, ba.lo.amin(0), ba.hi.amax(0));
  const int64_t ka = ia.size(0);
  if (ka == 0 || ib.size(0) == 0) return out;

  // One mesh of both (b's indices shifted past a's vertices); keep the pairs across.
  const at::Tensor faces = at::cat({fa.index_select(0, ia), fb.index_select(0, ib) + va.size(0)});
  const int64_t budget = std::max<int64_t>(max_pairs, int64_t{1} << 22);
  const SelfIntersections x = find_self_intersections(at::cat({va, vb}), faces, budget);
  out.complete = x.count <= budget;
  const at::Tensor pairs = x.pairs.contiguous();
  const int64_t* p = pairs.data_ptr<int64_t>();
  const int64_t* pa = ia.data_ptr<int64_t>();
  const int64_t* pb = ib.data_ptr<int64_t>();
  std::vector<int64_t> across;
  for (int64_t q = 0; q < pairs.size(0); ++q) {
    const int64_t i = p[2 * q], j = p[2 * q + 1];  // i < j
    if (j < ka) {
      ++out.self_a;
    } else if (i >= ka) {
      ++out.self_b;
    } else {
      if (out.count < max_pairs) across.insert(across.end(), {pa[i], pb[j - ka]});
      ++out.count;
    }
  }
  out.pairs = at::tensor(across, at::kLong).view({-1, 2}).clone();
  return out;
}

}  // namespace dama::geometry
