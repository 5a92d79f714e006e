#include "dama/importer/import_subject.h"

#include <ATen/ATen.h>

#include <cmath>
#include <optional>

#include "dama/body/load.h"
#include "dama/core/atomic_write.h"
#include "dama/core/clock.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/geometry/mesh_distance.h"
#include "dama/geometry/trimesh.h"
#include "dama/io/dataset.h"
#include "dama/io/image.h"
#include "dama/io/npz.h"
#include "dama/synth/scene.h"
#include "dama/synth/synthesize.h"

namespace fs = std::filesystem;

namespace dama::importer {
namespace {

constexpr int64_t kFitBodyFaces = 8000;  // built-in template while fitting (params carry over)
constexpr double kCastDepth = 0.03;      // m behind each body face the label rays start
constexpr double kCastReach = 0.08;      // m beyond it they look for clothing

// Keeps the parts whose decision has a label; face labels follow.
void drop_ignored(SubjectMesh& subject, Labelling& labelling) {
  std::vector<Part> kept;
  std::vector<at::Tensor> labels;
  int64_t start = 0;
  for (std::size_t k = 0; k < subject.parts.size(); ++k) {
    const int64_t n = subject.parts[k].faces.size(0);
    if (labelling.decisions[k].label != 0) {
      kept.push_back(std::move(subject.parts[k]));
      labels.push_back(labelling.face_labels.narrow(0, start, n));
    }
    start += n;
  }
  subject.parts = std::move(kept);
  labelling.face_labels = at::cat(labels).contiguous();
}

body::BodyModel load_model(const ImportOptions& o, int64_t builtin_faces) {
  body::BodySpec spec;
  spec.model = o.body_model;
  spec.model_path = o.model_path;
  spec.smplx.gender = o.gender;
  spec.builtin.target_faces = builtin_faces;
  return body::load_body_model(spec);
}

// (F) uint8: the label of the outermost subject surface crossed by a ray along each body face's
// normal, from kCastDepth behind the face to kCastReach beyond it; skin where none is crossed.
at::Tensor outermost_labels(const geometry::MeshDistance& subject, const at::Tensor& labels,
                            const at::Tensor& body_vertices, const at::Tensor& body_faces) {
  const at::Tensor n = geometry::face_normals(body_vertices, body_faces);
  at::Tensor origin = geometry::face_centres(body_vertices, body_faces) - kCastDepth * n;
  at::Tensor reach = at::full({n.size(0)}, kCastDepth + kCastReach, at::kFloat);
  at::Tensor out = at::full({n.size(0)}, static_cast<int64_t>(kSkin), at::kLong);
  for (int crossing = 0; crossing < 8; ++crossing) {
    const at::Tensor t = subject.ray_hits(origin, n, kCastDepth + kCastReach);
    const at::Tensor hit = at::isfinite(t) & (t <= reach);
    if (!hit.any().item<bool>()) break;
    const at::Tensor idx = hit.nonzero().view(-1);
    const at::Tensor point =
        origin.index_select(0, idx) + t.index_select(0, idx).unsqueeze(1) * n.index_select(0, idx);
    const at::Tensor face = subject.closest_points(point).faces;
    out.index_copy_(0, idx, labels.index_select(0, face));
    // Continue just past the crossing with what is left of the reach.
    const at::Tensor step = at::where(hit, t + 1e-4f, at::zeros_like(t));
    origin = origin + step.unsqueeze(1) * n;
    reach = at::where(hit, reach - step, at::zeros_like(reach));
  }
  return out.to(at::kByte);
}

// The subject's faces `keep` (F) bool as a coloured mesh of only the vertices they use.
synth::ColoredMesh submesh(const MergedMesh& m, const at::Tensor& keep) {
  const at::Tensor faces = m.faces.index_select(0, keep.nonzero().view(-1));
  at::Tensor used = at::zeros({m.vertices.size(0)}, at::kBool);
  used.index_fill_(0, faces.reshape(-1), true);
  const at::Tensor remap = used.to(at::kLong).cumsum(0) - 1;
  const at::Tensor idx = used.nonzero().view(-1);
  synth::ColoredMesh out;
  out.mesh.vertices = m.vertices.index_select(0, idx).contiguous();
  out.mesh.faces = remap.index_select(0, faces.reshape(-1)).view({-1, 3}).contiguous();
  out.colors = m.colors.index_select(0, idx).contiguous();
  return out;
}

// Front and side views of the subject with the fitted body over it: the body's outline in blue,
// red where the body lies in front of (outside) the subject.
at::Tensor fit_overlay(const MergedMesh& subject, const at::Tensor& body_vertices,
                       const at::Tensor& body_faces, double yaw, double height) {
  render::MeshRenderInput s;
  s.vertices = subject.vertices;
  s.faces = subject.faces;
  s.vertex_colors = subject.colors;
  s.face_uvs = subject.face_uvs;
  s.texture = subject.texture;
  s.vertex_normals = subject.normals;
  render::MeshRenderInput b;
  b.vertices = body_vertices;
  b.faces = body_faces;
  render::MeshRenderSettings settings;
  settings.background = {1.f, 1.f, 1.f};
  settings.lighting = synth::scene_lighting();
  const geometry::Vec3 target{0, height / 2, 0};
  std::vector<at::Tensor> panels;
  for (const double azimuth : {yaw, yaw + 3.14159265358979 / 2}) {
    const double d = 1.15 * height + 0.1;
    const geometry::Vec3 eye{target.x + d * std::sin(azimuth), target.y,
                             target.z + d * std::cos(azimuth)};
    const geometry::Camera cam = geometry::look_at(eye, target, {0, 1, 0}, 50, 448, 512);
    const render::MeshRenderResult rs = render::render_mesh(s, cam, settings);
    const render::MeshRenderResult rb = render::render_mesh(b, cam);
    const at::Tensor body = rb.face_id >= 0;
    const at::Tensor none = rs.face_id < 0;
    const at::Tensor out_front =
        body & (none | (rb.depth.squeeze(2) < rs.depth.squeeze(2) - 0.002));
    // The body's outline: its silhouette less the silhouette eroded by two pixels.
    const at::Tensor mask = body.to(at::kFloat).view({1, 1, cam.height, cam.width});
    const at::Tensor eroded = -at::max_pool2d(-mask, {5, 5}, {1, 1}, {2, 2});
    const at::Tensor outline = ((mask - eroded) > 0.5).view({cam.height, cam.width});
    at::Tensor img = rs.rgb.clone();
    const at::Tensor blue = at::tensor({0.1f, 0.3f, 1.f}).view({1, 1, 3});
    const at::Tensor red = at::tensor({1.f, 0.1f, 0.1f}).view({1, 1, 3});
    img = at::where(outline.unsqueeze(2), blue.expand_as(img), img);
    img = at::where(out_front.unsqueeze(2), 0.3 * img + 0.7 * red, img);
    panels.push_back(img);
  }
  return at::cat(panels, 1).clamp(0, 1).contiguous();
}

Json fit_json(const BodyFitReport& f) {
  return {{"start", f.start},
          {"skin_to_body_mean_mm", f.skin_mean_mm},
          {"skin_to_body_p95_mm", f.skin_p95_mm},
          {"body_outside_clothing_percent", f.outside_percent},
          {"body_outside_skin_percent", f.outside_skin_percent},
          {"loss", f.loss},
          {"iterations", f.iterations},
          {"seconds", f.seconds},
          {"verdict", f.verdict}};
}

Json import_json(const ImportOptions& o, const ImportReport& r) {
  Json parts = Json::array();
  for (const auto& d : r.labels.decisions) {
    parts.push_back({{"part", d.part},
                     {"triangles", d.triangles},
                     {"label", d.label == 0 ? "ignored" : label_name(d.label)},
                     {"why", d.reason}});
  }
  const at::Tensor t = r.placement.translation;
  return {{"version", 1},
          {"source", fs::absolute(o.mesh).string()},
          {"parts", parts},
          {"units", {{"metres_per_unit", r.placement.scale}, {"why", r.placement.scale_reason}}},
          {"up", r.placement.up},
          {"translation_m",
           Json::array({t[0].item<double>(), t[1].item<double>(), t[2].item<double>()})},
          {"height_m", r.placement.height_m},
          {"faces", r.faces},
          {"vertices", r.vertices},
          {"warnings", r.warnings},
          {"render", {{"resolution", o.resolution}, {"supersample", o.supersample}}},
          {"body", {{"model", o.body_model}, {"given_fit", o.body_params.string()}}}};
}

ImportReport import_into(const ImportOptions& o, const fs::path& out) {
  ImportReport report;
  auto t = Clock::now();
  SubjectMesh subject = read_subject_mesh(o.mesh);
  report.labels = label_parts(subject, o.labels);
  log_info("import: ", o.mesh.string(), ": ", subject.parts.size(), " parts\n",
           report.labels.table());
  drop_ignored(subject, report.labels);
  report.placement = place_subject(subject, o.placement);
  report.warnings = subject.warnings;
  for (const auto& w : subject.warnings) log_warn("import: ", w);
  log_info("import: units: ", report.placement.scale_reason, "; up ", report.placement.up,
           "; height ", report.placement.height_m, " m");
  const MergedMesh mesh = merge_parts(subject);
  report.parts = static_cast<int64_t>(subject.parts.size());
  report.faces = mesh.faces.size(0);
  report.vertices = mesh.vertices.size(0);
  const at::Tensor& labels = report.labels.face_labels;
  report.seconds_read = seconds_since(t);

  // The body.
  t = Clock::now();
  const body::BodyModel fit_model = load_model(o, kFitBodyFaces);
  std::optional<body::BodyParams> given;
  if (!o.body_params.empty()) {
    given = body::read_body_params(o.body_params);
    given->validate(o.body_params.string());
    // The given fit is in the file's frame: move it as the mesh moved (z-up turns are not
    // supported for a given fit, since they would rotate the body about its pelvis).
    require(o.placement.up == "y" || o.placement.up == "+y", "--body-params",
            "a given body fit needs a y-up mesh (--up y)");
    require(std::abs(report.placement.scale - 1) < 1e-9, "--body-params",
            "a given body fit needs a mesh in metres (the body cannot be scaled)");
    given->transl = given->transl + report.placement.translation.to(at::kFloat);
  }
  report.fit =
      fit_body(fit_model, mesh.vertices, mesh.faces, labels, o.fit, given ? &*given : nullptr);
  const BodyFitReport& f = report.fit;
  const std::string fit_line =
      "import: body fit (" + f.start + "): skin " + std::to_string(f.skin_mean_mm) + " mm mean, " +
      std::to_string(f.skin_p95_mm) + " mm p95; " + std::to_string(f.outside_percent) +
      " % of the clothed body outside its clothing, " + std::to_string(f.outside_skin_percent) +
      " % of the body under skin outside it: " + f.verdict;
  if (f.poor) {
    log_warn(fit_line);
  } else {
    log_info(fit_line);
  }
  report.seconds_fit = seconds_since(t);

  // The views.
  t = Clock::now();
  synth::AvatarMesh render_mesh;
  render_mesh.input.vertices = mesh.vertices;
  render_mesh.input.faces = mesh.faces;
  render_mesh.input.vertex_colors = mesh.colors;
  render_mesh.input.face_uvs = mesh.face_uvs;
  render_mesh.input.texture = mesh.texture;
  render_mesh.input.vertex_normals = mesh.normals;
  render_mesh.input.face_labels = labels;
  render_mesh.face_start = mesh.part_start;
  synth::RigOptions rig_options = o.rig;
  rig_options.width = rig_options.height = o.resolution;
  const synth::Rig rig = synth::make_rig(mesh.vertices, rig_options);
  io::Dataset dataset;
  dataset.root = out;
  dataset.labels = label_names();
  dataset.body.model = o.body_model;
  dataset.body.model_path = o.body_model == "smplx" ? fs::absolute(o.model_path).string() : "";
  dataset.body.params = "body.npz";
  const synth::RenderedViews views = synth::write_views(render_mesh, rig, o.supersample, dataset);
  at::Tensor seen = at::zeros({mesh.faces.size(0)}, at::kBool);
  for (const synth::ViewImages& img : views.images) {
    const at::Tensor ids = img.face_id.reshape(-1);
    seen.index_fill_(0, ids.index_select(0, (ids >= 0).nonzero().view(-1)), true);
  }
  report.seconds_render = seconds_since(t);

  // Ground truth and metadata.
  t = Clock::now();
  body::write_body_params_npz(out / "body.npz", report.fit.params);
  fs::create_directories(out / "gt");
  const geometry::MeshDistance surface(mesh.vertices, mesh.faces);
  {
    const body::BodyModel template_model =
        o.body_model == "builtin" ? load_model(o, o.body_faces) : fit_model;
    const at::Tensor bv = template_model.pose(report.fit.params).vertices;
    io::write_npy(out / "gt" / "face_labels.npy",
                  outermost_labels(surface, labels, bv, template_model.faces()));
    io::write_png(
        out / "fit.png",
        fit_overlay(mesh, fit_model.pose(report.fit.params).vertices, fit_model.faces(),
                    report.fit.params.global_orient[1].item<double>(), report.placement.height_m));
  }
  const std::uint64_t seed = o.fit.seed * 1000003ull + 11;
  for (int label = 1; label < kNumLabels; ++label) {
    at::Tensor keep = labels == label;
    if (label == kSkin) keep = keep & seen;  // the hidden body under clothes is not skin
    if (!keep.any().item<bool>()) continue;
    const synth::ColoredMesh part = submesh(mesh, keep);
    const std::string name = label_name(label);
    synth::write_colored_mesh(out / "gt" / (name + ".ply"), part);
    const synth::SurfaceSamples s = synth::sample_surface(part, o.samples, seed + 17 * label);
    synth::write_samples(out / "gt" / ("samples_" + name + ".ply"), s);
    const at::Tensor kept = keep.nonzero().view(-1).contiguous();  // the part's faces in the mesh
    const std::vector<int64_t> ids(kept.data_ptr<int64_t>(),
                                   kept.data_ptr<int64_t>() + kept.numel());
    synth::write_samples(
        out / "gt" / ("visible_" + name + ".ply"),
        synth::select_samples(s, synth::visible_samples(s, ids, views.cameras, views.images)));
  }
  const synth::ColoredMesh full{{mesh.vertices, mesh.faces}, mesh.colors};
  synth::write_colored_mesh(out / "gt" / "full.ply", full);
  std::vector<int64_t> identity(static_cast<std::size_t>(mesh.faces.size(0)));
  for (std::size_t f = 0; f < identity.size(); ++f) identity[f] = static_cast<int64_t>(f);
  const synth::SurfaceSamples all = synth::sample_surface(full, o.samples, seed + 3);
  synth::write_samples(out / "gt" / "samples_full.ply",
                       synth::select_samples(all, synth::visible_samples(
                                                      all, identity, views.cameras, views.images)));
  write_json(out / "fit.json", fit_json(report.fit));
  write_json(out / "import.json", import_json(o, report));
  io::write_scene_json(dataset);
  report.seconds_write = seconds_since(t);
  io::read_dataset(out);  // self-check: the dataset must validate
  return report;
}

}  // namespace

ImportReport import_subject(const ImportOptions& o, const fs::path& out) {
  require(o.resolution >= 16 && o.resolution <= 8192, "--res", "resolution must be in 16..8192");
  require(o.supersample >= 1 && o.supersample <= 8, "--supersample", "must be in 1..8");
  require(o.samples >= 0 && o.samples <= 10000000, "--samples", "must be in 0..10000000");
  require(o.fit.iterations >= 0 && o.fit.iterations <= 100000, "--fit-iterations",
          "must be in 0..100000");
  require(o.body_faces >= 1000 && o.body_faces <= 1000000, "--body-faces",
          "must be in 1000..1000000");
  require(o.body_model == "builtin" || o.body_model == "smplx", "--body",
          "must be builtin or smplx, got '" + o.body_model + "'");
  require(o.body_model != "smplx" || !o.model_path.empty(), "--model-path",
          "--body smplx needs --model-path (SMPLX_NEUTRAL.npz or its folder)");
  ImportReport report;
  write_folder_atomic(out, o.overwrite, [&](const fs::path& tmp) { report = import_into(o, tmp); });
  return report;
}

}  // namespace dama::importer
