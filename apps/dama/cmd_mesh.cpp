// dama mesh: simulation-ready garment meshes of an avatar (OBJ and PLY with vertex colours, and
// optionally a skinned GLB each), checked against the body and the layers below them, plus the
// posed body as the simulator's collider and a report.json of the checks.
#include <ATen/ATen.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "command.h"
#include "dama/avatar/garment_mesh.h"
#include "dama/avatar/layered_avatar.h"
#include "dama/compose/layers.h"
#include "dama/core/atomic_write.h"
#include "dama/core/clock.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/geometry/trimesh.h"
#include "dama/io/gltf.h"
#include "dama/io/mesh_import.h"
#include "dama/io/mesh_io.h"

namespace fs = std::filesystem;
using dama::Json;
using dama::avatar::ClearanceCheck;
using dama::avatar::GarmentMesh;

namespace {

struct Args {
  std::string avatar, out, layers, pose = "posed", body_model;
  bool glb = false, strict = false;
  int iterations = 3, repair_rounds = 8;
  double inflate_mm = 2.0, clearance_mm = 0.5;
};

// What assimp sees in a written GLB.
struct GlbCheck {
  std::int64_t meshes = 0, vertices = 0, faces = 0, bones = 0;
  double max_weight_error = 0;  // max over vertices of |Σ bone weights − 1|
  bool ok = false;
};

GlbCheck check_glb(const fs::path& path, const GarmentMesh& mesh) {
  const dama::io::ImportedScene scene = dama::io::import_scene(path);
  GlbCheck c;
  c.meshes = static_cast<std::int64_t>(scene.meshes.size());
  if (c.meshes != 1) return c;
  const dama::io::ImportedMesh& m = scene.meshes[0];
  c.vertices = m.num_vertices;
  c.faces = m.num_faces;
  c.bones = static_cast<std::int64_t>(m.bone_names.size());
  c.max_weight_error = m.num_vertices ? (m.bone_weight_sums - 1).abs().max().item<double>() : 0.0;
  c.ok = c.vertices == mesh.vertices.size(0) && c.faces == mesh.faces.size(0) && c.bones > 0 &&
         c.max_weight_error <= 1e-4;
  return c;
}

dama::io::MeshData mesh_data(const GarmentMesh& m) {
  return {m.vertices, m.faces, m.normals, m.colors};
}

Json check_json(const ClearanceCheck& c) {
  return {{"against", c.name},
          {"min_distance_mm", 1000 * c.min_distance},
          {"vertices_inside", c.inside},
          {"vertices_too_close", c.too_close},
          {"crossing_pairs", c.crossings},
          {"ok", c.ok()}};
}

Json mesh_json(const GarmentMesh& m) {
  Json lower = Json::array();
  for (const auto& l : m.lower) lower.push_back(check_json(l));
  return {{"vertices", m.vertices.size(0)},
          {"faces", m.faces.size(0)},
          {"body", check_json(m.body)},
          {"lower", lower},
          {"self_crossing_pairs", m.self_crossings},
          {"moved_vertices", m.moved_vertices},
          {"max_move_mm", 1000 * m.max_move},
          {"repair_rounds", m.repair_rounds},
          {"ok", m.ok()}};
}

std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

void print_table(const std::vector<GarmentMesh>& meshes) {
  std::printf("%-10s %8s %8s %12s %7s %6s %6s %7s %8s  %s\n", "layer", "vertices", "faces",
              "body min mm", "inside", "cross", "self", "moved", "max mm",
              "lower layers (min mm / cross)");
  for (const auto& m : meshes) {
    std::string lower;
    for (const auto& l : m.lower) {
      lower += (lower.empty() ? "" : ", ") + l.name + " " + fixed(1000 * l.min_distance, 2) +
               " / " + std::to_string(l.crossings);
    }
    std::printf("%-10s %8lld %8lld %12.2f %7lld %6lld %6lld %7lld %8.2f  %s%s\n", m.name.c_str(),
                static_cast<long long>(m.vertices.size(0)), static_cast<long long>(m.faces.size(0)),
                1000 * m.body.min_distance, static_cast<long long>(m.body.inside),
                static_cast<long long>(m.body.crossings), static_cast<long long>(m.self_crossings),
                static_cast<long long>(m.moved_vertices), 1000 * m.max_move,
                lower.empty() ? "-" : lower.c_str(), m.ok() ? "" : "  FAILS");
  }
}

// Writes <name>.glb per mesh (extracted at the bind pose) and re-imports each with assimp.
Json write_glbs(const fs::path& out, const std::vector<GarmentMesh>& bind_meshes,
                const dama::model::BodyRig& rig, const dama::model::PosedRig& bind,
                std::int64_t& failures) {
  Json report = Json::object();
  for (const auto& m : bind_meshes) {
    const fs::path path = out / (m.name + ".glb");
    dama::io::write_glb(path, dama::avatar::skinned_garment(m, rig, bind));
    const GlbCheck c = check_glb(path, m);
    std::printf("%s: %lld vertices, %lld faces, %lld bones, max |sum of weights - 1| %.2g: %s\n",
                path.string().c_str(), static_cast<long long>(c.vertices),
                static_cast<long long>(c.faces), static_cast<long long>(c.bones),
                c.max_weight_error, c.ok ? "re-imported ok" : "RE-IMPORT CHECK FAILED");
    if (!c.ok) {
      dama::log_warn(path.string(), ": assimp re-import does not match the written mesh");
      ++failures;
    }
    if (!m.ok()) ++failures;
    Json j = mesh_json(m);
    j["file"] = m.name + ".glb";
    j["reimport"] = {{"meshes", c.meshes},
                     {"vertices", c.vertices},
                     {"faces", c.faces},
                     {"bones", c.bones},
                     {"max_weight_error", c.max_weight_error},
                     {"ok", c.ok}};
    report[m.name] = j;
  }
  return report;
}

void run(const Args& args) {
  const auto start = dama::Clock::now();
  const dama::avatar::LayeredAvatar avatar = dama::avatar::load_avatar(args.avatar);
  dama::avatar::BodyReference body = avatar.body;
  if (!args.body_model.empty()) body.model_path = args.body_model;
  const dama::model::BodyRig rig =
      dama::avatar::make_rig(body, (fs::path(args.avatar) / "avatar.json").string());
  dama::avatar::check_anchors(avatar, rig, args.avatar);
  const std::vector<int> layers =
      dama::avatar::garment_layer_indices(avatar, dama::compose::split_names(args.layers));
  dama::require(!layers.empty(), "--layers",
                "the avatar has no garment layers (name skin or hair explicitly to mesh them)");
  const fs::path out = args.out.empty() ? fs::path(args.avatar) / "meshes" : fs::path(args.out);
  // The whole set is written to a temporary folder and moved into place: a killed run leaves the
  // previous meshes or none. Only a previous `dama mesh` output is replaced.
  const bool replaces_meshes = fs::exists(out / "report.json") && fs::exists(out / "body.obj");
  std::error_code ec;
  dama::require(replaces_meshes || !fs::exists(out, ec) || fs::is_empty(out, ec), out.string(),
                "exists and holds files other than a previous dama mesh output; choose another "
                "--out");
  dama::avatar::GarmentMeshOptions o;
  o.smoothing_iterations = args.iterations;
  o.inflation = args.inflate_mm / 1000;
  o.min_clearance = args.clearance_mm / 1000;
  o.repair_rounds = args.repair_rounds;

  const dama::body::BodyParams bind_params = dama::body::canonical_params(avatar.body.params);
  const bool canonical = args.pose == "canonical";
  const dama::model::PosedRig posed =
      dama::model::pose_rig(rig, canonical ? bind_params : avatar.body.params);
  const std::vector<GarmentMesh> meshes =
      dama::avatar::extract_garment_meshes(avatar, layers, posed, rig, o);

  std::int64_t failures = 0;
  double seconds = 0;
  dama::write_folder_atomic(out, replaces_meshes, [&](const fs::path& dir) {
    const at::Tensor body_vertices = posed.coarse_vertices.to(at::kCPU);
    dama::io::write_obj(dir / "body.obj",
                        {body_vertices,
                         rig.coarse.faces(),
                         dama::geometry::vertex_normals(body_vertices, rig.coarse.faces()),
                         {}});
    Json layer_report = Json::array();
    for (const auto& m : meshes) {
      dama::io::write_obj(dir / (m.name + ".obj"), mesh_data(m));
      dama::io::write_ply_mesh(dir / (m.name + ".ply"), mesh_data(m));
      Json j = mesh_json(m);
      j["name"] = m.name;
      j["label"] = dama::label_name(m.label);
      j["files"] = {m.name + ".obj", m.name + ".ply"};
      layer_report.push_back(j);
      failures += !m.ok();
    }
    print_table(meshes);

    Json glb = nullptr;
    if (args.glb) {
      const dama::model::PosedRig bind =
          canonical ? posed : dama::model::pose_rig(rig, bind_params);
      const std::vector<GarmentMesh> bind_meshes =
          canonical ? meshes : dama::avatar::extract_garment_meshes(avatar, layers, bind, rig, o);
      glb = write_glbs(dir, bind_meshes, rig, bind, failures);
    }
    seconds = dama::seconds_since(start);
    const Json report = {{"avatar", args.avatar},
                         {"pose", args.pose},
                         {"options",
                          {{"smoothing_iterations", o.smoothing_iterations},
                           {"smoothing_lambda", o.smoothing_lambda},
                           {"inflation_mm", 1000 * o.inflation},
                           {"min_clearance_mm", 1000 * o.min_clearance},
                           {"repair_rounds", o.repair_rounds}}},
                         {"body",
                          {{"file", "body.obj"},
                           {"vertices", body_vertices.size(0)},
                           {"faces", rig.coarse.num_faces()}}},
                         {"layers", layer_report},
                         {"glb", glb},
                         {"failures", failures},
                         {"seconds", seconds}};
    dama::write_json(dir / "report.json", report);
  });
  std::printf("meshes written to %s in %.1f s%s\n", out.string().c_str(), seconds,
              failures ? " -- SOME CHECKS FAIL, see report.json" : "");
  dama::require(!(args.strict && failures), "dama mesh",
                std::to_string(failures) + " meshes fail their checks (--strict)");
}

void setup(CLI::App& cmd) {
  auto args = std::make_shared<Args>();
  cmd.add_option("--avatar", args->avatar, "avatar directory (dama reconstruct --out)")->required();
  cmd.add_option("--layers", args->layers,
                 "comma-separated layer names (default: every layer but skin and hair)");
  cmd.add_option("--out", args->out, "output folder (default: <avatar>/meshes)");
  cmd.add_option("--pose", args->pose, "posed (the avatar's own pose, default) | canonical")
      ->check(CLI::IsMember({"posed", "canonical"}));
  cmd.add_flag("--glb", args->glb,
               "also write <layer>.glb: the garment at the bind pose, skinned to the body");
  cmd.add_option("--iterations", args->iterations, "Laplacian smoothing iterations (default 3)")
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--inflate-mm", args->inflate_mm, "outward inflation, mm (default 2)")
      ->check(dama::cli::finite_in(0, 100));
  cmd.add_option("--clearance-mm", args->clearance_mm,
                 "required clearance to the body and lower layers, mm (default 0.5)")
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--repair-rounds", args->repair_rounds,
                 "rounds of pushing failing vertices outward (default 8; 0: check only)")
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--body-model", args->body_model,
                 "SMPL-X model file or folder (body.model = smplx)");
  cmd.add_flag("--strict", args->strict, "exit with an error when a check still fails");
  cmd.callback([args] { run(*args); });
}

const dama::cli::Registration reg(
    "mesh", "simulation-ready garment meshes (OBJ/PLY, skinned GLB) with intersection checks",
    setup);

}  // namespace
