#include "dama/synth/synthesize.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <array>

#include "dama/body/builtin.h"
#include "dama/core/atomic_write.h"
#include "dama/core/clock.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/core/progress.h"
#include "dama/io/dataset.h"
#include "dama/io/gltf.h"
#include "dama/io/image.h"
#include "dama/io/mesh_io.h"
#include "dama/io/npz.h"
#include "dama/synth/scene.h"

namespace fs = std::filesystem;

namespace dama::synth {
namespace {

Json rgb_json(const Rgb& c) {
  return Json::array({c[0], c[1], c[2]});
}

Json subject_json(const SubjectSpec& s) {
  Json garments = Json::array();
  for (const auto& g : s.garments) {
    garments.push_back({{"kind", garment_kind_name(g.kind)},
                        {"label", label_name(g.label())},
                        {"pattern", pattern_name(g.pattern.kind)},
                        {"color", g.color},
                        {"base_rgb", rgb_json(g.pattern.base)},
                        {"accent_rgb", rgb_json(g.pattern.accent)},
                        {"offset_m", g.offset},
                        {"looseness_m", g.looseness},
                        {"wrinkle_m", g.wrinkle},
                        {"length", g.length},
                        {"hem_m", g.hem},
                        {"open_front", g.open_front},
                        {"description", g.describe()}});
  }
  return {
      {"id", s.id},
      {"seed", s.seed},
      {"summary", s.summary()},
      {"shape",
       {{"height", s.height}, {"girth", s.girth}, {"shoulders", s.shoulders}, {"hips", s.hips}}},
      {"pose_deg",
       {{"arms_down", s.arm_down_deg},
        {"elbows", s.elbow_bend_deg},
        {"legs_apart", s.leg_spread_deg},
        {"knees", s.knee_bend_deg},
        {"yaw", s.yaw_deg}}},
      {"skin_tone", s.skin_tone},
      {"skin_rgb", rgb_json(s.skin)},
      {"garments", garments}};
}

// (F) uint8: for each face of the unrefined body, the label of the outermost layer above it (skin
// where no garment is), by majority over its refined child faces (ties: the outer label).
at::Tensor body_face_labels(const DressedAvatar& avatar, int64_t coarse_faces) {
  const int64_t refined = avatar.body.num_faces;
  const int64_t children = refined / coarse_faces;
  std::vector<std::uint8_t> outermost(static_cast<std::size_t>(refined), kSkin);
  for (const GarmentMesh& g : avatar.garments) {  // innermost first
    for (const int64_t f : g.base_face) outermost[f] = static_cast<std::uint8_t>(g.label());
  }
  const std::vector<int>& order = default_layer_order();
  auto rank = [&order](int label) {
    return std::find(order.begin(), order.end(), label) - order.begin();
  };
  at::Tensor labels = at::empty({coarse_faces}, at::kByte);
  for (int64_t f = 0; f < coarse_faces; ++f) {
    std::array<int, kNumLabels> votes{};
    for (int64_t c = f * children; c < (f + 1) * children; ++c) ++votes[outermost[c]];
    int best = kSkin;
    for (int l = 1; l < kNumLabels; ++l) {
      if (votes[l] > votes[best] || (votes[l] == votes[best] && rank(l) > rank(best))) best = l;
    }
    labels[f] = static_cast<std::uint8_t>(best);
  }
  return labels;
}

// Mesh names the import heuristics recognise.
const char* glb_part_name(GarmentKind kind) {
  switch (kind) {
    case GarmentKind::kTShirt:
      return "TShirt";
    case GarmentKind::kLongSleeve:
      return "LongSleeveShirt";
    case GarmentKind::kTrousers:
      return "Trousers";
    case GarmentKind::kShorts:
      return "Shorts";
    case GarmentKind::kJacket:
      return "Jacket";
    case GarmentKind::kShoes:
      return "Shoes";
    case GarmentKind::kHair:
      return "Hair";
  }
  return "Garment";
}

// The rendered mesh as one part per layer (body, then each garment), each with only the
// vertices its faces use.
std::vector<io::GlbPart> glb_parts(const AvatarMesh& mesh, const DressedAvatar& avatar) {
  std::vector<io::GlbPart> parts;
  for (std::size_t i = 0; i + 1 < mesh.face_start.size(); ++i) {
    const at::Tensor faces = mesh.input.faces.slice(0, mesh.face_start[i], mesh.face_start[i + 1]);
    const auto [used, inverse] = at::_unique(faces.reshape({-1}), true, true);
    io::GlbPart p;
    p.name = i == 0 ? "Body" : glb_part_name(avatar.garments[i - 1].spec.kind);
    p.material = i == 0 ? "Skin" : p.name + "Material";
    p.vertices = mesh.input.vertices.index_select(0, used);
    p.faces = inverse.reshape({-1, 3});
    p.colors = mesh.input.vertex_colors.index_select(0, used);
    parts.push_back(std::move(p));
  }
  return parts;
}

// Everything synthesize() writes, into the folder `out`.
SynthReport synthesize_into(const SynthOptions& o, const fs::path& out) {
  SynthReport report;
  const SubjectSpec subject = make_subject(o.subject, o.seed);
  report.subject = subject.summary();
  log_info("synth: subject ", subject.id, ": ", subject.summary());

  // Body.
  auto t = Clock::now();
  body::BuiltinOptions builtin;
  builtin.target_faces = o.body_faces;
  const body::BodyModel model = body::make_builtin_body(builtin);
  const body::BodyParams truth = subject_body_params(subject);
  const body::BodyParams fitted =
      fitted_body_params(truth, model, o.fit_noise, o.seed ^ (0x5eedull + subject.id));
  const BodySurface surface = body_surface(model, truth);
  report.seconds_body = seconds_since(t);

  // Garments.
  t = Clock::now();
  const DressedAvatar avatar = dress_body(surface, subject, o.dress);
  report.seconds_dress = seconds_since(t);
  report.repairs = avatar.repairs;
  report.layering = avatar.check.summary();
  report.body_faces = avatar.body_faces.size(0);
  for (const auto& g : avatar.garments) report.garment_faces += g.mesh.num_faces();
  log_info("synth: ", avatar.garments.size(), " garments, ", report.garment_faces, " faces, ",
           avatar.repairs, " repair rounds; ", report.layering);

  // Views.
  t = Clock::now();
  const AvatarMesh mesh = avatar_mesh(avatar);
  RigOptions rig_options = o.rig;
  rig_options.width = rig_options.height = o.resolution;
  const Rig rig = make_rig(mesh.input.vertices, rig_options);
  report.radius = rig.radius;
  io::Dataset dataset;
  dataset.root = out;
  dataset.labels = label_names();
  dataset.body.model = "builtin";
  dataset.body.params = "body.npz";
  const RenderedViews views = write_views(mesh, rig, o.supersample, dataset);
  const std::vector<ViewImages>& images = views.images;
  const std::vector<geometry::Camera>& cameras = views.cameras;
  report.seconds_render = seconds_since(t);

  // Ground truth and metadata.
  t = Clock::now();
  body::write_body_params_npz(out / "body.npz", fitted);
  fs::create_directories(out / "gt");
  body::write_body_params_npz(out / "gt" / "body.npz", truth);
  {
    io::MeshData body_mesh;
    body_mesh.vertices = surface.posed_vertices;
    body_mesh.faces = surface.faces;
    io::write_ply_mesh(out / "gt" / "body.ply", body_mesh);
  }
  io::write_npy(out / "gt" / "face_labels.npy", body_face_labels(avatar, surface.faces.size(0)));
  const std::uint64_t sample_seed = o.seed * 1000003ull + static_cast<std::uint64_t>(subject.id);
  std::vector<int64_t> render_face;
  const ColoredMesh full = full_surface(avatar, &render_face);
  // Each layer's samples, and the part of them a view sees (a scan's view of that layer).
  auto write_layer = [&](const std::string& name, const ColoredMesh& cm, std::uint64_t seed,
                         int64_t first_face) {
    write_colored_mesh(out / "gt" / (name + ".ply"), cm);
    const SurfaceSamples s = sample_surface(cm, o.samples, seed);
    write_samples(out / "gt" / ("samples_" + name + ".ply"), s);
    const std::vector<int64_t> ids(render_face.begin() + first_face,
                                   render_face.begin() + first_face + cm.mesh.num_faces());
    write_samples(out / "gt" / ("visible_" + name + ".ply"),
                  select_samples(s, visible_samples(s, ids, cameras, images)));
  };
  const ColoredMesh skin = skin_surface(avatar);
  int64_t first_face = skin.mesh.num_faces();  // full_surface: the skin's faces, then garments
  for (std::size_t i = 0; i < avatar.garments.size(); ++i) {
    const GarmentMesh& g = avatar.garments[i];
    write_layer(label_name(g.label()), {g.mesh, avatar.garment_colors[i]},
                sample_seed + 17 * (i + 1), first_face);
    first_face += g.mesh.num_faces();
  }
  write_layer("skin", skin, sample_seed + 5, 0);
  write_colored_mesh(out / "gt" / "full.ply", full);
  const SurfaceSamples all = sample_surface(full, o.samples, sample_seed + 3);
  write_samples(out / "gt" / "samples_full.ply",
                select_samples(all, visible_samples(all, render_face, cameras, images)));
  if (o.export_glb) io::write_parts_glb(out / "subject.glb", glb_parts(mesh, avatar));

  Json synth = {
      {"version", 1},
      {"subject", subject_json(subject)},
      {"rig",
       {{"radius_m", rig.radius},
        {"target", Json::array({rig.target.x, rig.target.y, rig.target.z})},
        {"fov_x_deg", rig_options.fov_x_deg},
        {"train_views", rig_options.train_views},
        {"test_views", rig_options.test_views},
        {"test_elevation_deg", rig_options.test_elevation_deg}}},
      {"render",
       {{"resolution", o.resolution}, {"supersample", o.supersample}, {"background", "white"}}},
      {"fit_noise",
       {{"rotation_deg", o.fit_noise.rotation_deg},
        {"shape", o.fit_noise.shape},
        {"translation_m", o.fit_noise.translation}}},
      {"layering",
       {{"check", report.layering},
        {"repair_rounds", avatar.repairs},
        {"min_gap_m", o.dress.min_gap}}},
      {"body_faces", report.body_faces},
      {"garment_faces", report.garment_faces}};
  write_json(out / "synth.json", synth);
  io::write_scene_json(dataset);
  report.seconds_write = seconds_since(t);
  io::read_dataset(out);  // self-check: the dataset must validate
  return report;
}

}  // namespace

RenderedViews write_views(const AvatarMesh& mesh, const Rig& rig, int supersample,
                          io::Dataset& dataset) {
  RenderedViews out;
  ProgressBar bar("render", static_cast<long>(rig.views.size()));
  for (std::size_t i = 0; i < rig.views.size(); ++i) {
    const RigView& view = rig.views[i];
    ViewImages img = render_view(mesh, view.camera, supersample);
    io::DatasetView dv;
    dv.camera = view.camera;
    dv.split = view.split;
    dv.image = "images/" + view.camera.name + ".png";
    dv.mask = "masks/" + view.camera.name + ".png";
    io::write_png(dataset.root / dv.image, img.rgba);
    io::write_label_png(dataset.root / dv.mask, img.labels);
    dataset.views.push_back(dv);
    out.cameras.push_back(view.camera);
    img.rgba = at::Tensor();  // keep depth and face ids only
    out.images.push_back(std::move(img));
    bar.update(static_cast<long>(i + 1));
  }
  return out;
}

SynthReport synthesize(const SynthOptions& o, const fs::path& out) {
  require(o.resolution >= 16 && o.resolution <= 8192, "--res", "resolution must be in 16..8192");
  require(o.supersample >= 1 && o.supersample <= 8, "--supersample", "must be in 1..8");
  require(o.samples >= 0, "--samples", "must not be negative");
  SynthReport report;
  write_folder_atomic(out, o.overwrite,
                      [&](const fs::path& tmp) { report = synthesize_into(o, tmp); });
  return report;
}

}  // namespace dama::synth
