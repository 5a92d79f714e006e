#include "dama/recon/body_refinement.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>
#include <utility>

#include "dama/body/skeleton.h"
#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/core/progress.h"
#include "dama/geometry/knn.h"
#include "dama/geometry/mesh_checks.h"
#include "dama/geometry/trimesh.h"
#include "dama/recon/stage_common.h"

namespace dama::recon {
namespace {

constexpr double kReferenceSide = 256.0;
constexpr int kContourGridSide = 1024;  // the outline's grid: at least this many cells a side
constexpr double kRimCosine = 0.1;      // |n̂ · ray| below this: a vertex on the body's rim
constexpr double kDegree = M_PI / 180.0;

// Squared distance transform of one line (Felzenszwalb & Huttenlocher): d[q] = min_p (q−p)² + f[p].
void distance_transform_1d(const std::vector<double>& f, std::vector<double>& d) {
  const int n = static_cast<int>(f.size());
  std::vector<int> v(n);
  std::vector<double> z(n + 1);
  int k = 0;
  v[0] = 0;
  z[0] = -std::numeric_limits<double>::infinity();
  z[1] = std::numeric_limits<double>::infinity();
  auto meet = [&](int q, int p) {  // where the parabolas of q and p intersect
    return ((f[q] + double(q) * q) - (f[p] + double(p) * p)) / (2.0 * (q - p));
  };
  for (int q = 1; q < n; ++q) {
    double s = meet(q, v[k]);
    while (s <= z[k]) s = meet(q, v[--k]);  // z[0] = −∞ stops it
    ++k;
    v[k] = q;
    z[k] = s;
    z[k + 1] = std::numeric_limits<double>::infinity();
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[k + 1] < q) ++k;
    d[q] = double(q - v[k]) * (q - v[k]) + f[v[k]];
  }
}

// The body model's inputs: pose (55,3), shape (S), translation (3), on the model's device.
struct ModelInputs {
  at::Tensor pose, shape, transl;
};

ModelInputs model_inputs(const body::BodyModel& model, const body::BodyParams& p) {
  return {model.full_pose(p), model.shape_vector(p),
          p.transl.to(model.device(), at::kFloat).reshape({3})};
}

// `base` moved by `d`.
ModelInputs offset_inputs(const ModelInputs& base, const BodyDeltas& d) {
  ModelInputs in;
  in.pose = at::cat(
      {base.pose.slice(0, 0, kRefinedJoints) + d.rotations, base.pose.slice(0, kRefinedJoints)});
  in.shape = base.shape;
  if (d.betas.defined() && d.betas.numel() > 0)
    in.shape = at::cat(
        {in.shape.slice(0, 0, d.betas.numel()) + d.betas, in.shape.slice(0, d.betas.numel())});
  in.transl = base.transl + d.translation;
  return in;
}

// The body `base` moved by `d`: its vertices (V,3) and their normals (V,3), and the same vertices
// moving with pose and translation only, the shape offsets detached (V,3). One batch of two
// through the body model.
struct OffsetBody {
  at::Tensor vertices, normals, shape_fixed_vertices;
};

OffsetBody offset_body(const body::BodyModel& model, const ModelInputs& base, const BodyDeltas& d) {
  const ModelInputs in = offset_inputs(base, d);
  const auto posed =
      model.forward(at::stack({in.pose, in.pose}), at::stack({in.shape, in.shape.detach()}),
                    at::stack({in.transl, in.transl}));
  return {posed.vertices[0], posed.normals[0], posed.vertices[1]};
}

// One training view as the refinement sees it.
struct MaskView {
  at::Tensor rotation;     // (3,3) world → camera
  at::Tensor translation;  // (3)
  at::Tensor focal;        // (2) fx, fy
  at::Tensor centre_px;    // (2) cx − ½, cy − ½: the principal point in index coordinates
  int width = 0, height = 0;
  double unit = 1;            // pixels → pixels of a 256-pixel side
  DistanceField outside;      // (H,W) distance to the foreground, px
  at::Tensor skin_pixels;     // (S,2) float32 (x, y) pixel centres labelled skin, index coords
  at::Tensor garment_pixels;  // (G,2) float32 likewise, pixels labelled upper or lower
  double skin_tolerance = 0;  // px: a skin pixel this close to a coverage point is covered
  at::Tensor centre;          // (3) camera centre, world
  // Signed distance (px) to the subject's outline, from its coverage (alpha when the image has
  // one) upsampled `edge_scale` times: (H·s, W·s), > 0 outside.
  DistanceField edge_distance;
  int edge_scale = 1;
  at::Tensor contour_ok;  // (H,W) bool: skin or background, no other label within 2 px
};

// The view's tensors on `device`.
MaskView to_device(MaskView v, at::Device device) {
  for (at::Tensor* t : {&v.rotation, &v.translation, &v.focal, &v.centre_px, &v.skin_pixels,
                        &v.garment_pixels, &v.centre, &v.contour_ok}) {
    if (t->defined()) *t = t->to(device);
  }
  for (DistanceField* f : {&v.outside, &v.edge_distance}) {
    if (f->defined()) *f = f->to(device);
  }
  return v;
}

// Points (V,3) → index coordinates (V,2) of their projections (pixel centres at integers).
at::Tensor project(const MaskView& v, const at::Tensor& points) {
  const auto pc = at::matmul(points, v.rotation.t()) + v.translation.view({1, 3});
  const auto z = pc.narrow(1, 2, 1).clamp_min(1e-3);
  return pc.narrow(1, 0, 2) / z * v.focal + v.centre_px;
}

// Bilinear value of the containment distance at xy (V,2) in view `v`.
at::Tensor outside_distance_at(const MaskView& v, const at::Tensor& xy) {
  return v.outside.sample(xy);
}

// Signed distance (px of the view) to the outline at xy (V,2): the fine field, sampled at the
// same points (a fine cell centre i lies at (i + 0.5) / s − 0.5 in view index coordinates).
at::Tensor edge_distance_at(const MaskView& v, const at::Tensor& xy) {
  return v.edge_distance.sample(xy) / v.edge_scale;
}

// (H,W) bool: pixels within `radius` (Chebyshev) of a true pixel of `m` (H,W) bool.
at::Tensor dilated(const at::Tensor& m, int radius) {
  const auto f = m.to(at::kFloat).view({1, 1, m.size(0), m.size(1)});
  return at::max_pool2d(f, {2 * radius + 1, 2 * radius + 1}, {1, 1}, {radius, radius})
      .squeeze()
      .gt(0.5);
}

// Points that cover the body's surface about twice as densely as its vertices: the vertices, the
// edge midpoints and the face centroids, each Σ weights · vertices[corners]. For N = V + E + F
// points: corners (N,3) int64 and weights (N,3) float32; edges (E,2) and faces (F,3) int64.
struct CoverageTable {
  at::Tensor corners, weights, edges, faces;
};

CoverageTable coverage_table(std::int64_t num_vertices, const at::Tensor& faces) {
  CoverageTable t;
  t.edges = geometry::edge_topology(faces).edges;
  t.faces = faces;
  const auto vertex_ids = at::arange(num_vertices, at::kLong);
  const auto e0 = t.edges.select(1, 0), e1 = t.edges.select(1, 1);
  t.corners = at::cat(
      {at::stack({vertex_ids, vertex_ids, vertex_ids}, 1), at::stack({e0, e1, e1}, 1), faces});
  auto rows = [](float a, float b, float c, std::int64_t n) {
    return at::tensor(std::vector<float>{a, b, c}).view({1, 3}).expand({n, 3});
  };
  t.weights = at::cat({rows(1, 0, 0, num_vertices), rows(0.5f, 0.5f, 0, t.edges.size(0)),
                       rows(1 / 3.f, 1 / 3.f, 1 / 3.f, faces.size(0))})
                  .contiguous();
  return t;
}

// All the coverage points of `vertices` (V,3), in the table's order: (V + E + F, 3).
at::Tensor coverage_points(const CoverageTable& t, const at::Tensor& vertices) {
  const auto corner = [&](const at::Tensor& ids, int k) {
    return vertices.index_select(0, ids.select(1, k));
  };
  return at::cat({vertices, 0.5 * (corner(t.edges, 0) + corner(t.edges, 1)),
                  (corner(t.faces, 0) + corner(t.faces, 1) + corner(t.faces, 2)) / 3.0});
}

// The coverage points `ids` (S) of `vertices` (V,3), differentiable: (S,3).
at::Tensor coverage_points_at(const CoverageTable& t, const at::Tensor& vertices,
                              const at::Tensor& ids) {
  const auto corners = t.corners.index_select(0, ids).view({-1});
  const auto w = t.weights.index_select(0, ids).unsqueeze(2);  // (S,3,1)
  return (vertices.index_select(0, corners).view({-1, 3, 3}) * w).sum(1);
}

// Median projected distance (px) between a vertex and its face's edge midpoint in view `v`.
double median_spacing_px(const MaskView& v, const at::Tensor& vertices, const at::Tensor& faces) {
  const auto xy = project(v, vertices);
  const auto a = xy.index_select(0, faces.select(1, 0));
  const auto b = xy.index_select(0, faces.select(1, 1));
  return 0.5 * (a - b).norm(2, 1).median().item<double>();
}

// Every `step`-th pixel of `selected` (H,W) bool, as index coordinates (S,2).
at::Tensor pixel_centres(const at::Tensor& selected, int max_pixels) {
  const auto ij = selected.nonzero();  // (S,2) rows, cols
  const std::int64_t s = ij.size(0);
  const std::int64_t step =
      std::max<std::int64_t>(1, (s + max_pixels - 1) / std::max(1, max_pixels));
  const auto kept = ij.slice(0, 0, s, step).to(at::kFloat);
  return at::stack({kept.select(1, 1), kept.select(1, 0)}, 1).contiguous();
}

std::vector<MaskView> mask_views(const std::vector<View>& views, const body::BodyModel& model,
                                 const body::BodyParams& given, const Stage1Config& cfg) {
  std::vector<MaskView> out;
  const auto vertices = model.pose(given).vertices;
  for (const auto& view : views) {
    if (!view.mask.defined()) continue;
    const auto fg = view.mask > 0;
    if (!fg.any().item<bool>()) {
      log_warn("body fit: view ", view.camera.name, " has an empty mask; not used");
      continue;
    }
    MaskView m;
    const auto w2c = view.camera.world_to_camera_tensor();
    m.rotation = w2c.slice(0, 0, 3).slice(1, 0, 3).contiguous();
    m.translation = w2c.slice(0, 0, 3).select(1, 3).contiguous();
    m.focal = at::tensor({view.camera.fx(), view.camera.fy()}, at::kFloat);
    m.centre_px = at::tensor({view.camera.cx() - 0.5, view.camera.cy() - 0.5}, at::kFloat);
    m.width = view.camera.width;
    m.height = view.camera.height;
    m.unit = kReferenceSide / std::max(m.width, m.height);
    // Zero up to half a pixel beyond the last foreground centre: the silhouette's own edge.
    m.outside = DistanceField((distance_to_foreground(fg) - 0.5).clamp_min(0));
    m.skin_pixels = pixel_centres(view.mask == kSkin, cfg.body_skin_pixels);
    // Not shoes (a sole and a toe box), jackets (a flared hem) or hair: they are not centred on
    // the body and pulled an exact fit off its truth.
    const auto garment = (view.mask == kUpper) | (view.mask == kLower);
    m.garment_pixels = pixel_centres(garment, cfg.body_skin_pixels);
    m.skin_tolerance = std::max(0.5, 0.75 * median_spacing_px(m, vertices, model.faces()));
    if (cfg.body_lambda_contour > 0) {
      m.centre = -at::matmul(m.rotation.t(), m.translation);
      m.edge_scale = std::max(1, kContourGridSide / std::max(m.width, m.height));
      const auto cov =
          view.alpha.defined() ? view.alpha.squeeze(2).to(at::kFloat) : fg.to(at::kFloat);
      const double s = m.edge_scale;
      m.edge_distance = DistanceField(signed_distance_to_outline(cov.contiguous(), m.edge_scale), s,
                                      0.5 * s - 0.5);
      const auto other = (view.mask != kBackground) & (view.mask != kSkin);
      m.contour_ok = dilated(view.mask == kSkin, 2) & ~dilated(other, 2);
    }
    out.push_back(std::move(m));
  }
  return out;
}

struct Objective {
  at::Tensor total, silhouette_px, skin_px;
};

// BodyDeltas on `device`, differentiably (no copy where they are there).
BodyDeltas to_device(const BodyDeltas& d, at::Device device) {
  const auto on = [&](const at::Tensor& t) { return t.defined() ? t.to(device) : t; };
  return {on(d.rotations), on(d.translation), on(d.betas)};
}

// The objective on `device`: the views (made on the CPU) and the body model are copied there;
// the nearest-coverage searches run on the CPU.
class BodyObjective {
 public:
  BodyObjective(const std::vector<MaskView>& views, const body::BodyModel& model,
                const body::BodyParams& given, const Stage1Config& cfg, at::Device device)
      : model_(model.to_device(device)),
        given_(model_inputs(model_, given)),
        cfg_(cfg),
        device_(device) {
    for (const MaskView& v : views) views_.push_back(to_device(v, device));
    const CoverageTable t = coverage_table(model.num_vertices(), model.faces());
    coverage_ = {t.corners.to(device), t.weights.to(device), t.edges.to(device),
                 t.faces.to(device)};
  }

  std::size_t num_views() const { return views_.size(); }
  std::int64_t num_betas() const { return std::min(model_.num_betas(), given_.shape.size(0)); }

  // Over every `stride`-th view starting at `first` (all views by default); `deltas` anywhere.
  Objective operator()(const BodyDeltas& deltas, std::size_t first = 0,
                       std::size_t stride = 1) const {
    const bool garments = cfg_.body_lambda_garment > 0;
    const BodyDeltas d = to_device(deltas, device_);
    // The garment term moves pose and placement only: through the shape it would fatten the body
    // into its clothes.
    const OffsetBody body = offset_body(model_, given_, d);
    const at::Tensor& v = body.vertices;
    const at::Tensor& posed_only = body.shape_fixed_vertices;
    const auto zero = [&] { return at::zeros({}, at::device(device_)); };
    at::Tensor silhouette = zero(), skin = zero(), garment = zero(), contour = zero();
    std::size_t used = 0;
    for (std::size_t i = first; i < views_.size(); i += stride, ++used) {
      const MaskView& view = views_[i];
      const auto xy = project(view, v);
      silhouette = silhouette + view.unit * outside_distance_at(view, xy).mean();
      if (cfg_.body_lambda_contour > 0) contour = contour + contour_px(view, v, body.normals, xy);
      const bool garment_view = garments && view.garment_pixels.size(0) > 0;
      if (view.skin_pixels.size(0) == 0 && !garment_view) continue;
      const geometry::PlaneIndex cover = projected_coverage(view, v);
      if (view.skin_pixels.size(0) > 0)
        skin = skin + uncovered_px(view, v, cover, view.skin_pixels).mean();
      if (garment_view) {
        const double sigma = cfg_.body_garment_sigma_px;
        const auto x2 = uncovered_px(view, posed_only, cover, view.garment_pixels).pow(2);
        garment = garment + (sigma * x2 / (x2 + sigma * sigma)).mean();
      }
    }
    const double n = static_cast<double>(std::max<std::size_t>(1, used));
    silhouette = silhouette / n;
    skin = skin / n;
    garment = garment / n;
    contour = contour / n;
    const BodyPrior prior{cfg_.body_lambda_pose, cfg_.body_pose_sigma_deg,
                          cfg_.body_lambda_translation, cfg_.body_translation_sigma,
                          cfg_.body_lambda_shape};
    return {cfg_.body_lambda_silhouette * silhouette + cfg_.body_lambda_skin * skin +
                cfg_.body_lambda_garment * garment + cfg_.body_lambda_contour * contour +
                body_prior(d, prior),
            silhouette, skin};
  }

 private:
  // Mean robust distance (px of a 256-pixel side) of the body's rim vertices to the outline where
  // the outline is skin against background: the rim of a bare limb lies on its silhouette's edge,
  // at the sub-pixel place the coverage says. ρ(e) = e² / (e² + 1 px²); rim vertices more than
  // 3 px from the outline (occluded, or facing another part) are not counted.
  at::Tensor contour_px(const MaskView& view, const at::Tensor& v, const at::Tensor& normals,
                        const at::Tensor& xy) const {
    const auto d = edge_distance_at(view, xy);
    at::Tensor rim;  // (V) float32: 1 for the vertices counted
    {
      at::NoGradGuard no_grad;
      const auto ray = v.detach() - view.centre.view({1, 3});
      const auto cosine = (normals.detach() * ray).sum(1) / ray.norm(2, 1);
      const auto ij = xy.detach().round().to(at::kLong);
      const auto inside = (ij.select(1, 0) >= 0) & (ij.select(1, 0) < view.width) &
                          (ij.select(1, 1) >= 0) & (ij.select(1, 1) < view.height);
      const auto flat = (ij.select(1, 1).clamp(0, view.height - 1) * view.width +
                         ij.select(1, 0).clamp(0, view.width - 1));
      const auto ok = view.contour_ok.view({-1}).index_select(0, flat);
      const auto near = d.detach().abs() < 3.0;
      rim = ((cosine.abs() < kRimCosine) & inside & ok & near).to(at::kFloat);
    }
    const auto e2 = (view.unit * d).pow(2);
    // The mean over the rim (0 without one), weighted rather than selected: a selection would
    // read its size off the device.
    return (rim * (e2 / (e2 + 1.0))).sum() / rim.sum().clamp_min(1.0);
  }

  // A search index over the coverage points of `vertices` projected into `view`.
  geometry::PlaneIndex projected_coverage(const MaskView& view, const at::Tensor& vertices) const {
    at::NoGradGuard no_grad;
    return geometry::PlaneIndex(project(view, coverage_points(coverage_, vertices.detach())));
  }

  // Distance (px of a 256-pixel side) from each of `pixels` (P,2) beyond the nearest projected
  // coverage point, less the view's tolerance: (P). The nearest point is found without autograd
  // in `cover`; only those points are rebuilt with it (the same gradient, a smaller graph).
  at::Tensor uncovered_px(const MaskView& view, const at::Tensor& vertices,
                          const geometry::PlaneIndex& cover, const at::Tensor& pixels) const {
    const auto nearest = cover.nearest(pixels).to(device_);
    const auto gap =
        (project(view, coverage_points_at(coverage_, vertices, nearest)) - pixels).norm(2, 1);
    return view.unit * (gap - view.skin_tolerance).clamp_min(0);
  }

  std::vector<MaskView> views_;
  body::BodyModel model_;
  ModelInputs given_;  // the given fit's, computed once
  const Stage1Config& cfg_;
  at::Device device_;
  CoverageTable coverage_;
};

BodyDeltas scaled(const BodyDeltas& d, double s) {
  return {d.rotations.detach() * s, d.translation.detach() * s, d.betas.detach() * s};
}

std::int64_t self_intersections(const body::BodyModel& model, const body::BodyParams& p) {
  return geometry::find_self_intersections(model.pose(p).vertices, model.faces(), 0).count;
}

// `r` with the given fit as its result, and the given fit's figures as the refined ones.
BodyRefinement kept_given(BodyRefinement r, const body::BodyParams& given) {
  r.params = given;
  r.kept_given = true;
  r.loss_refined = r.loss_given;
  r.silhouette_refined_px = r.silhouette_given_px;
  r.self_intersections_refined = r.self_intersections_given;
  return r;
}

}  // namespace

DistanceField::DistanceField(const at::Tensor& values, double scale, double shift) {
  require(values.dim() == 2 && values.size(0) >= 2 && values.size(1) >= 2, "distance field",
          "needs at least 2×2 cells");
  const double w = static_cast<double>(values.size(1)), h = static_cast<double>(values.size(0));
  grid_ = values.to(at::kFloat).contiguous().view({1, 1, values.size(0), values.size(1)});
  // align_corners: −1 and 1 are the first and last cell centres.
  to_normalised_ = at::tensor({2 * scale / (w - 1), 2 * scale / (h - 1)}, at::kFloat);
  offset_ = at::tensor({2 * shift / (w - 1) - 1, 2 * shift / (h - 1) - 1}, at::kFloat);
  half_extent_ = at::tensor({(w - 1) / 2, (h - 1) / 2}, at::kFloat);
}

DistanceField DistanceField::to(at::Device device) const {
  DistanceField f = *this;
  for (at::Tensor* t : {&f.grid_, &f.to_normalised_, &f.offset_, &f.half_extent_}) {
    *t = t->to(device);
  }
  return f;
}

at::Tensor DistanceField::sample(const at::Tensor& xy) const {
  const auto g = xy * to_normalised_ + offset_;  // (N,2)
  // Border padding samples at the clamped point, where the clamp's gradient is zero.
  const auto inside = at::grid_sampler_2d(grid_, g.view({1, 1, -1, 2}), /*bilinear*/ 0,
                                          /*border*/ 1, /*align_corners*/ true)
                          .view({-1});
  return inside + ((g - g.clamp(-1, 1)).abs() * half_extent_).sum(1);
}

at::Tensor offset_body_vertices(const body::BodyModel& model, const body::BodyParams& base,
                                const BodyDeltas& d) {
  const ModelInputs in = offset_inputs(model_inputs(model, base), d);
  return model.forward(in.pose.unsqueeze(0), in.shape.unsqueeze(0), in.transl.view({1, 3}))
      .vertices[0];
}

body::BodyParams apply(const body::BodyParams& base, const BodyDeltas& d) {
  body::BodyParams p = base;
  const auto r = d.rotations.detach();
  p.global_orient = base.global_orient.to(at::kFloat).reshape({3}) + r[0];
  p.body_pose = base.body_pose.to(at::kFloat).reshape({63}) + r.slice(0, 1).reshape({63});
  p.transl = base.transl.to(at::kFloat).reshape({3}) + d.translation.detach();
  p.betas = base.betas.to(at::kFloat).clone();
  if (d.betas.defined() && d.betas.numel() > 0)
    p.betas.slice(0, 0, d.betas.numel()).add_(d.betas.detach());
  return p;
}

at::Tensor body_prior(const BodyDeltas& d, const BodyPrior& w) {
  const double sigma = w.pose_sigma_deg * kDegree;
  const auto sq = d.rotations.pow(2).sum(1);
  auto p = w.lambda_pose * (sq / (sq + sigma * sigma)).sum() +
           w.lambda_translation * d.translation.pow(2).sum() /
               (w.translation_sigma * w.translation_sigma);
  if (d.betas.defined() && d.betas.numel() > 0) p = p + w.lambda_shape * d.betas.pow(2).sum();
  return p;
}

at::Tensor distance_to_foreground(const at::Tensor& foreground) {
  const std::int64_t h = foreground.size(0), w = foreground.size(1);
  const auto fg = foreground.to(at::kCPU, at::kBool).contiguous();
  const bool* in = fg.data_ptr<bool>();
  auto out = at::empty({h, w}, at::kFloat);
  if (h == 0 || w == 0) return out;
  if (!fg.any().item<bool>()) return out.fill_(std::numeric_limits<float>::infinity());
  constexpr double kFar = 1e20;
  std::vector<double> grid(h * w);
  for (std::int64_t i = 0; i < h * w; ++i) grid[i] = in[i] ? 0.0 : kFar;
  std::vector<double> f, d;
  f.resize(h);
  d.resize(h);
  for (std::int64_t x = 0; x < w; ++x) {
    for (std::int64_t y = 0; y < h; ++y) f[y] = grid[y * w + x];
    distance_transform_1d(f, d);
    for (std::int64_t y = 0; y < h; ++y) grid[y * w + x] = d[y];
  }
  f.resize(w);
  d.resize(w);
  float* o = out.data_ptr<float>();
  for (std::int64_t y = 0; y < h; ++y) {
    std::copy(grid.begin() + y * w, grid.begin() + (y + 1) * w, f.begin());
    distance_transform_1d(f, d);
    for (std::int64_t x = 0; x < w; ++x) o[y * w + x] = static_cast<float>(std::sqrt(d[x]));
  }
  return out;
}

at::Tensor signed_distance_to_outline(const at::Tensor& coverage, int scale) {
  const auto fine = scale == 1 ? coverage
                               : at::upsample_bilinear2d(
                                     coverage.view({1, 1, coverage.size(0), coverage.size(1)}),
                                     {coverage.size(0) * scale, coverage.size(1) * scale}, false)
                                     .squeeze();
  const auto fg = fine >= 0.5;
  const auto out = (distance_to_foreground(fg) - 0.5).clamp_min(0);
  const auto in = (distance_to_foreground(~fg) - 0.5).clamp_min(0);
  return at::where(fg, -in, out).contiguous();
}

BodyRefinement refine_body(const std::vector<View>& views, const body::BodyModel& model,
                           const body::BodyParams& given, const Stage1Config& cfg,
                           const Checkpointer* checkpoints, int checkpoint_every,
                           at::Device device) {
  BodyRefinement out;
  const std::vector<MaskView> mv = mask_views(views, model, given, cfg);
  require(!mv.empty(), "stage1.refine_body",
          "no training view has a label mask to fit the body to");
  const BodyObjective objective(mv, model, given, cfg, device);
  const auto on_device = at::device(device);
  BodyDeltas d{at::zeros({kRefinedJoints, 3}, on_device), at::zeros({3}, on_device),
               at::zeros({objective.num_betas()}, on_device)};
  std::vector<ParamGroup> groups{
      {"body_rotations", &d.rotations, cfg.body_lr_pose, true},
      {"body_translation", &d.translation, cfg.body_lr_translation, true}};
  if (d.betas.numel() > 0) groups.push_back({"body_betas", &d.betas, cfg.body_lr_shape, true});
  const auto finished = named_tensors(groups);
  {
    at::NoGradGuard no_grad;
    const auto o = objective(scaled(d, 0));
    out.loss_given = o.total.item<double>();
    out.silhouette_given_px = o.silhouette_px.item<double>();
  }
  if (!checkpoints || !checkpoints->restore_finished("body", finished)) {
    StageOptimizer opt(groups, cfg.body_iterations, 0.05);
    const int start = checkpoints ? checkpoints->restore("body", opt) : 0;
    // Each iteration sees an interleaved subset of the views, every view every `stride` steps.
    const std::size_t per_step =
        static_cast<std::size_t>(std::max(1, cfg.body_views_per_iteration));
    const std::size_t stride = (objective.num_views() + per_step - 1) / per_step;
    ProgressBar bar("stage 1: body fit", cfg.body_iterations);
    for (int it = start; it < cfg.body_iterations; ++it) {
      const Objective o = objective(d, static_cast<std::size_t>(it) % stride, stride);
      opt.zero_grad();
      o.total.backward();
      opt.step(it);
      bar.update(it + 1, [&]() -> ProgressBar::Values {
        return {{"loss", o.total.item<double>()},
                {"outside px", o.silhouette_px.item<double>()},
                {"skin px", o.skin_px.item<double>()}};
      });
      if (checkpoints && checkpoint_every > 0 && (it + 1) % checkpoint_every == 0 &&
          it + 1 < cfg.body_iterations)
        checkpoints->save("body", it + 1, opt);
    }
    bar.finish();
    detach_to_cpu(groups);
    if (checkpoints) checkpoints->save_finished("body", finished);
  }
  detach_to_cpu(groups);

  // A refined body may not cross itself more than the given one did.
  out.self_intersections_given = self_intersections(model, given);
  double s = 1;
  out.self_intersections_refined = self_intersections(model, apply(given, d));
  while (out.self_intersections_refined > out.self_intersections_given && out.pullbacks < 4) {
    s *= 0.5;
    ++out.pullbacks;
    out.self_intersections_refined = self_intersections(model, apply(given, scaled(d, s)));
  }
  if (out.self_intersections_refined > out.self_intersections_given) {
    log_warn(
        "body fit: the refined body crosses itself more than the given one; keeping the given fit");
    return kept_given(std::move(out), given);
  }
  const BodyDeltas final_d = scaled(d, s);
  {
    at::NoGradGuard no_grad;
    const auto o = objective(final_d);
    out.loss_refined = o.total.item<double>();
    out.silhouette_refined_px = o.silhouette_px.item<double>();
  }
  // Adam on these non-smooth terms (nearest points, rim selection) can end above its start: from
  // an exact fit at 512² it did, with a few views or all of them per step.
  if (!(out.loss_refined < out.loss_given)) {
    log_warn("body fit: the refinement did not lower the objective on all the views (",
             out.loss_given, " → ", out.loss_refined, "); keeping the given fit");
    return kept_given(std::move(out), given);
  }
  out.params = apply(given, final_d);
  return out;
}

}  // namespace dama::recon
