// dama body: pose a body model and export the mesh, print its statistics, or render a preview.
#include <ATen/ATen.h>

#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>

#include "command.h"
#include "dama/body/body_checks.h"
#include "dama/body/load.h"
#include "dama/body/motion.h"
#include "dama/body/skeleton.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/geometry/camera.h"
#include "dama/geometry/mesh_checks.h"
#include "dama/io/image.h"
#include "dama/io/mesh_io.h"
#include "dama/render/mesh_renderer.h"

namespace {

struct Options {
  std::string body = "builtin";
  std::string model_path;
  std::string gender = "neutral";
  bool flat_hand_mean = false;
  int64_t faces = 30000;
  std::string params;
  std::string motion;
  int64_t frame = 0;
  int subdivide = 0;
  std::string out;
  std::string png;
  bool stats = false;
};

void print_stats(const dama::body::BodyModel& model, const dama::body::PosedBody& posed) {
  namespace geo = dama::geometry;
  const geo::TopologyReport topo = geo::check_topology(posed.vertices, model.faces());
  const geo::TriangleQuality q = geo::triangle_quality(posed.vertices, model.faces());
  std::printf("model: %s\n", model.name().c_str());
  std::printf("vertices: %lld\nfaces: %lld\n", static_cast<long long>(model.num_vertices()),
              static_cast<long long>(model.num_faces()));
  std::printf("topology: %s; watertight %s, genus %lld\n", topo.summary().c_str(),
              topo.watertight() ? "yes" : "no", static_cast<long long>(topo.genus()));
  std::printf("triangle quality: %s\n", q.summary().c_str());
  std::printf(
      "self-intersecting face pairs: %lld\n",
      static_cast<long long>(geo::find_self_intersections(posed.vertices, model.faces(), 0).count));
  const at::Tensor v = posed.vertices;
  std::printf("bounding box: x [%.3f, %.3f] y [%.3f, %.3f] z [%.3f, %.3f] m\n",
              v.select(1, 0).min().item<float>(), v.select(1, 0).max().item<float>(),
              v.select(1, 1).min().item<float>(), v.select(1, 1).max().item<float>(),
              v.select(1, 2).min().item<float>(), v.select(1, 2).max().item<float>());
  std::printf("joints (posed, metres):\n");
  for (int64_t j = 0; j < model.num_joints(); ++j) {
    std::printf("  %2lld %-16s % .4f % .4f % .4f\n", static_cast<long long>(j),
                model.joint_names()[j].c_str(), posed.joints[j][0].item<float>(),
                posed.joints[j][1].item<float>(), posed.joints[j][2].item<float>());
  }
  // 90° elbow and knee bends of the unposed model.
  const struct {
    int64_t joint;
    float x, y, z;
  } bends[] = {{dama::body::kLeftElbow, 0, -1, 0},
               {dama::body::kRightElbow, 0, 1, 0},
               {dama::body::kLeftKnee, 1, 0, 0},
               {dama::body::kRightKnee, 1, 0, 0}};
  for (const auto& b : bends) {
    const auto c = dama::body::check_bend(model, b.joint,
                                          at::tensor({b.x, b.y, b.z}, at::kDouble) * (M_PI / 2));
    std::printf(
        "bend %s 90 deg: local volume ratio %.4f (%lld faces), flipped faces %lld, "
        "self-intersecting pairs %lld\n",
        c.joint.c_str(), c.local_volume_ratio, static_cast<long long>(c.faces_in_region),
        static_cast<long long>(c.flipped_faces), static_cast<long long>(c.self_intersections));
  }
}

// A front and a three-quarter view side by side, lit, on white.
void render_preview(const std::string& path, const at::Tensor& vertices, const at::Tensor& faces) {
  const at::Tensor lo = std::get<0>(vertices.min(0)), hi = std::get<0>(vertices.max(0));
  const at::Tensor centre = 0.5 * (lo + hi);
  const double size = (hi - lo).max().item<double>();
  const dama::geometry::Vec3 target{centre[0].item<double>(), centre[1].item<double>(),
                                    centre[2].item<double>()};
  dama::render::MeshRenderInput mesh;
  mesh.vertices = vertices;
  mesh.faces = faces;
  mesh.face_colors = at::full({faces.size(0), 3}, 0.82f);
  mesh.face_colors.select(1, 0).fill_(0.86f);
  mesh.face_colors.select(1, 2).fill_(0.76f);
  dama::render::MeshRenderSettings settings;
  settings.supersample = 2;
  settings.background = {1.f, 1.f, 1.f};
  settings.lighting.enabled = true;
  std::vector<at::Tensor> views;
  for (double azimuth : {0.0, 50.0}) {
    const double a = azimuth * M_PI / 180.0, d = 1.6 * size;
    const auto cam = dama::geometry::look_at(
        {target.x + d * std::sin(a), target.y + 0.15 * size, target.z + d * std::cos(a)}, target,
        {0, 1, 0}, 40.0, 420, 420);
    const auto r = dama::render::render_mesh(mesh, cam, settings);
    views.push_back(r.rgb);
  }
  dama::io::write_png(path, at::cat(views, 1).clamp(0, 1));
}

void run(const Options& o) {
  dama::require(o.stats || !o.out.empty() || !o.png.empty(), "dama body",
                "nothing to do: give --out, --png or --stats");
  dama::body::BodySpec spec;
  spec.model = o.body;
  spec.model_path = o.model_path;
  spec.smplx.gender = o.gender;
  spec.smplx.flat_hand_mean = o.flat_hand_mean;
  spec.builtin.target_faces = o.faces;
  spec.subdivide = o.subdivide;
  const dama::body::BodyModel model = dama::body::load_body_model(spec);

  dama::body::BodyParams params;
  if (!o.params.empty()) params = dama::body::read_body_params(o.params);
  if (!o.motion.empty()) {
    const dama::body::Motion motion = dama::body::read_amass_motion(o.motion);
    const dama::body::BodyParams frame = motion.frame(o.frame);
    const at::Tensor betas = o.params.empty() ? frame.betas : params.betas;
    params = frame;
    params.betas = betas;
  }
  const dama::body::PosedBody posed = model.pose(params);
  if (o.stats) print_stats(model, posed);
  if (!o.out.empty()) {
    dama::io::MeshData mesh;
    mesh.vertices = posed.vertices.contiguous();
    mesh.faces = model.faces();
    mesh.normals = posed.normals.contiguous();
    const std::string ext = std::filesystem::path(o.out).extension().string();
    if (ext == ".obj") {
      dama::io::write_obj(o.out, mesh);
    } else {
      dama::require(ext == ".ply", o.out, "the posed mesh is written as .ply or .obj");
      dama::io::write_ply_mesh(o.out, mesh);
    }
    dama::log_info("wrote ", o.out, " (", model.num_vertices(), " vertices, ", model.num_faces(),
                   " faces)");
  }
  if (!o.png.empty()) {
    render_preview(o.png, posed.vertices, model.faces());
    dama::log_info("wrote ", o.png);
  }
}

void setup(CLI::App& app) {
  auto o = std::make_shared<Options>();
  app.add_option("--body", o->body, "body model: builtin (default) or smplx")
      ->check(CLI::IsMember({"builtin", "smplx"}));
  app.add_option("--model-path", o->model_path,
                 "SMPL-X model: a SMPLX_<GENDER>.npz file or its folder");
  app.add_option("--gender", o->gender, "SMPL-X gender: neutral, male or female")
      ->check(CLI::IsMember({"neutral", "male", "female"}));
  app.add_flag("--flat-hand-mean", o->flat_hand_mean, "SMPL-X hand poses relative to a flat hand");
  app.add_option("--faces", o->faces, "built-in body: approximate face count (default 30000)");
  app.add_option("--params", o->params, "body parameters (.npz with SMPL-X names, or .json)");
  app.add_option("--motion", o->motion, "AMASS motion (.npz, SMPL-X or SMPL+H)");
  app.add_option("--frame", o->frame, "frame of --motion (default 0)");
  app.add_option("--subdivide", o->subdivide, "midpoint subdivision levels (1: 4x faces)");
  app.add_option("--out", o->out, "posed mesh (.ply or .obj)");
  app.add_option("--png", o->png, "preview render (.png)");
  app.add_flag("--stats", o->stats,
               "print vertex/face counts, triangle quality, joints and bend checks");
  app.callback([o] { run(*o); });
}

const dama::cli::Registration reg("body", "pose a body model, export it, print its statistics",
                                  setup);

}  // namespace
