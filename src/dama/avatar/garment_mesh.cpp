#include "dama/avatar/garment_mesh.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include <algorithm>
#include <sstream>
#include <unordered_set>

#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/core/log.h"
#include "dama/geometry/mesh_checks.h"
#include "dama/geometry/mesh_crossings.h"
#include "dama/geometry/mesh_distance.h"

namespace dama::avatar {
namespace {

constexpr std::int64_t kMaxPairs = std::int64_t{1} << 20;
constexpr double kMinPush = 2e-4;  // m, the least a repair round moves a failing vertex

// Mean over the Gaussians on each vertex's faces of per-Gaussian values (N,C) → (V,C).
// corners: (N,3) mesh vertex ids of each Gaussian's face.
at::Tensor vertex_means(const at::Tensor& values, const at::Tensor& corners,
                        std::int64_t num_vertices) {
  const at::Tensor index = corners.reshape({-1});
  const at::Tensor sum = at::zeros({num_vertices, values.size(1)}, values.options())
                             .index_add_(0, index, values.repeat_interleave(3, 0));
  const at::Tensor count = at::zeros({num_vertices}, values.options())
                               .index_add_(0, index, at::ones({index.size(0)}, values.options()));
  return sum / count.clamp_min(1).unsqueeze(1);
}

// Something a garment must stay outside of and not cross.
struct Collider {
  std::string name;
  geometry::MeshDistance distance;  // to a closed mesh
  at::Tensor vertices, faces;       // (Vc,3), (Fc,3): the triangles not to cross
  at::Tensor twin;                  // lower layers: (Vf) int64 its vertex on each fine vertex, −1
};

Collider body_collider(const model::PosedRig& posed, const model::BodyRig& rig) {
  const at::Tensor v = posed.coarse_vertices.detach().to(at::kCPU, at::kFloat).contiguous();
  const at::Tensor f = rig.coarse.faces().to(at::kCPU, at::kLong).contiguous();
  return {"body", geometry::MeshDistance(v, f), v, f, {}};
}

Collider lower_collider(const GarmentMesh& lower, const model::PosedRig& posed) {
  const std::int64_t nv = posed.surface.vertices.size(0);
  require(lower.body_vertex.max().item<std::int64_t>() < nv, "layer '" + lower.name + "'",
          "mesh was extracted on a different body");
  const geometry::TriMesh shell = garment_shell(lower, posed.surface);
  at::Tensor twin = at::full({nv}, -1, at::kLong);
  twin.index_put_({lower.body_vertex}, at::arange(lower.body_vertex.size(0), at::kLong));
  return {lower.name, geometry::MeshDistance(shell.vertices, shell.faces), lower.vertices,
          lower.faces, twin};
}

std::vector<Collider> colliders_for(const model::PosedRig& posed, const model::BodyRig& rig,
                                    const std::vector<GarmentMesh>& lower) {
  std::vector<Collider> out;
  out.push_back(body_collider(posed, rig));
  for (const auto& l : lower) out.push_back(lower_collider(l, posed));
  return out;
}

// Checks `mesh` against one collider and raises `need` (V) to the outward move along the body
// normals n (V,3) that each failing vertex needs: up to the clearance by signed distance, above
// the lower mesh's vertex on the same body vertex, and one push unit for crossing triangles.
ClearanceCheck check_against(const Collider& c, const GarmentMesh& mesh, const at::Tensor& n,
                             double clearance, at::Tensor& need) {
  const double unit = std::max(clearance, kMinPush);
  ClearanceCheck out;
  out.name = c.name;
  const at::Tensor sd = c.distance.signed_distance(mesh.vertices).to(at::kFloat);
  out.min_distance = sd.min().item<double>();
  out.inside = (sd < 0).sum().item<std::int64_t>();
  const at::Tensor close = sd < clearance;
  out.too_close = close.sum().item<std::int64_t>();
  at::Tensor push = at::where(close, -sd + clearance, at::zeros_like(sd));
  if (c.twin.defined()) {
    const at::Tensor twin = c.twin.index_select(0, mesh.body_vertex);
    const at::Tensor above =
        ((c.vertices.index_select(0, twin.clamp_min(0)) - mesh.vertices) * n).sum(1) + clearance;
    push = at::where(close.logical_and(twin >= 0), at::maximum(push, above), push);
  }
  const geometry::Crossings x =
      geometry::find_crossings(mesh.vertices, mesh.faces, c.vertices, c.faces, kMaxPairs);
  out.crossings = x.count;
  if (x.pairs.size(0) > 0) {
    const at::Tensor corners = mesh.faces.index_select(0, x.pairs.select(1, 0)).reshape({-1});
    const at::Tensor on_crossing =
        at::zeros({push.size(0)}, at::kBool).index_fill_(0, corners, true);
    push = at::where(on_crossing, push.clamp_min(unit), push);
  }
  need = at::maximum(need, push);
  return out;
}

// Fills mesh.body / mesh.lower; returns the outward move (V) each vertex needs (0: clear).
at::Tensor run_checks(GarmentMesh& mesh, const std::vector<Collider>& colliders,
                      const at::Tensor& n, double clearance) {
  at::Tensor need = at::zeros({mesh.vertices.size(0)}, at::kFloat);
  mesh.lower.clear();
  for (std::size_t k = 0; k < colliders.size(); ++k) {
    ClearanceCheck c = check_against(colliders[k], mesh, n, clearance, need);
    if (k == 0) {
      mesh.body = c;
    } else {
      mesh.lower.push_back(c);
    }
  }
  return need;
}

void finish(GarmentMesh& mesh) {
  mesh.normals = geometry::vertex_normals(mesh.vertices, mesh.faces);
  mesh.self_crossings = geometry::find_self_intersections(mesh.vertices, mesh.faces, 0).count;
}

// Pushes failing vertices outward along the body normals (Vf,3) and re-checks, for at most
// options.repair_rounds rounds; the checks of the last round stay in the mesh.
void repair(GarmentMesh& mesh, const std::vector<Collider>& colliders,
            const at::Tensor& body_normals, const GarmentMeshOptions& options) {
  const at::Tensor n = body_normals.index_select(0, mesh.body_vertex);
  const double clearance = options.min_clearance;
  const at::Tensor start = mesh.vertices;
  at::Tensor moved = at::zeros({mesh.vertices.size(0)}, at::kBool);
  mesh.repair_rounds = 0;
  for (int round = 0;; ++round) {
    const at::Tensor need = run_checks(mesh, colliders, n, clearance);
    const at::Tensor failing = need > 0;
    if (round >= options.repair_rounds || !failing.any().item<bool>()) break;
    const double margin = 0.5 * std::max(clearance, kMinPush);
    const at::Tensor step = at::where(failing, need + margin, at::zeros_like(need));
    mesh.vertices = (mesh.vertices + step.unsqueeze(1) * n).contiguous();
    moved.logical_or_(failing);
    ++mesh.repair_rounds;
  }
  mesh.moved_vertices = moved.sum().item<std::int64_t>();
  mesh.max_move = (mesh.vertices - start).norm(2, 1).max().item<double>();
  finish(mesh);
}

std::string failures(const GarmentMesh& mesh) {
  std::ostringstream out;
  auto describe = [&](const ClearanceCheck& c) {
    if (c.ok()) return;
    out << " [" << c.name << ": " << c.too_close << " vertices closer than the clearance ("
        << c.inside << " inside), " << c.crossings << " crossing triangle pairs]";
  };
  describe(mesh.body);
  for (const auto& l : mesh.lower) describe(l);
  return out.str();
}

}  // namespace

bool GarmentMesh::ok() const {
  return body.ok() &&
         std::all_of(lower.begin(), lower.end(), [](const ClearanceCheck& c) { return c.ok(); });
}

GarmentMesh garment_surface(const model::AnchoredGaussians& gaussians,
                            const model::AnchorSurface& surface,
                            const GarmentMeshOptions& options) {
  at::NoGradGuard no_grad;
  require(gaussians.size() > 0, "garment mesh", "the layer has no Gaussians");
  const at::Tensor face_id = gaussians.face_id.to(at::kCPU, at::kLong);
  const at::Tensor body_faces = surface.faces.to(at::kCPU, at::kLong);
  require(face_id.min().item<std::int64_t>() >= 0 &&
              face_id.max().item<std::int64_t>() < body_faces.size(0),
          "garment mesh",
          "face ids beyond the body's " + std::to_string(body_faces.size(0)) +
              " faces (a different body model?)");
  GarmentMesh m;
  // Faces: the unique body faces with Gaussians; vertices: their unique body vertices.
  const auto [unique_faces, gaussian_face] = at::_unique(face_id, true, true);
  m.body_face = unique_faces.contiguous();
  const at::Tensor corners = body_faces.index_select(0, m.body_face).reshape({-1});
  const auto [unique_vertices, corner_vertex] = at::_unique(corners, true, true);
  m.body_vertex = unique_vertices.contiguous();
  m.faces = corner_vertex.view({-1, 3}).contiguous();
  const std::int64_t nv = m.body_vertex.size(0);

  const at::Tensor gaussian_corners = m.faces.index_select(0, gaussian_face);  // (N,3)
  const at::Tensor means = model::means(gaussians, surface).detach().to(at::kCPU, at::kFloat);
  m.vertices = vertex_means(means, gaussian_corners, nv);
  const at::Tensor features = gaussians.features.detach().to(at::kCPU, at::kFloat);
  if (features.dim() == 2 && features.size(1) == 3) {
    m.colors = vertex_means(features, gaussian_corners, nv).clamp(0, 1).contiguous();
  }
  if (options.smoothing_iterations > 0) {
    m.vertices = geometry::laplacian_smooth(m.vertices, m.faces, options.smoothing_iterations,
                                            options.smoothing_lambda);
  }
  if (options.inflation != 0) {
    m.vertices = m.vertices + options.inflation * geometry::vertex_normals(m.vertices, m.faces);
  }
  m.vertices = m.vertices.contiguous();
  m.normals = geometry::vertex_normals(m.vertices, m.faces);
  return m;
}

geometry::TriMesh garment_shell(const GarmentMesh& mesh, const model::AnchorSurface& body) {
  const std::int64_t nv = mesh.vertices.size(0);
  const at::Tensor faces = mesh.faces.to(at::kCPU, at::kLong).contiguous();
  const std::int64_t* f = faces.data_ptr<std::int64_t>();
  const std::int64_t nf = faces.size(0);
  std::vector<std::int64_t> out(f, f + 3 * nf);
  out.reserve(6 * nf);
  for (std::int64_t i = 0; i < nf; ++i) {  // the base patch, reversed
    out.insert(out.end(), {nv + f[3 * i], nv + f[3 * i + 2], nv + f[3 * i + 1]});
  }
  std::unordered_set<std::int64_t> directed;  // edge a→b as a·V + b
  for (std::int64_t i = 0; i < 3 * nf; ++i) {
    directed.insert(f[i] * nv + f[i - i % 3 + (i + 1) % 3]);
  }
  for (std::int64_t i = 0; i < 3 * nf; ++i) {
    const std::int64_t a = f[i], b = f[i - i % 3 + (i + 1) % 3];
    if (directed.count(b * nv + a)) continue;
    // Boundary edge a→b: a wall quad down to the base, traversing it against both patches.
    out.insert(out.end(), {b, a, nv + a, b, nv + a, nv + b});
  }
  const at::Tensor on_body =
      body.vertices.to(at::kCPU, at::kFloat).index_select(0, mesh.body_vertex);
  const at::Tensor n =
      body.vertex_normals.to(at::kCPU, at::kFloat).index_select(0, mesh.body_vertex);
  const at::Tensor height = ((mesh.vertices - on_body) * n).sum(1, true);
  const at::Tensor base = on_body + (height.clamp_max(0) - kShellDepth) * n;
  return {at::cat({mesh.vertices.to(at::kFloat), base}).contiguous(),
          at::tensor(out, at::kLong).view({-1, 3}).clone()};
}

GarmentMesh extract_garment_mesh(const LayeredAvatar& avatar, int layer_index,
                                 const model::PosedRig& posed, const model::BodyRig& rig,
                                 const GarmentMeshOptions& options,
                                 const std::vector<GarmentMesh>& lower) {
  at::NoGradGuard no_grad;
  const int count = static_cast<int>(avatar.layers.size());
  require(layer_index >= 0 && layer_index < count, "layer index",
          "layer index " + std::to_string(layer_index) + " is out of range (the avatar has " +
              std::to_string(count) + " layers)");
  const Layer& layer = avatar.layers[layer_index];
  GarmentMesh m;
  try {
    m = garment_surface(layer.gaussians, posed.surface, options);
  } catch (const Error& e) {
    throw Error("layer '" + layer.name + "'", e.detail());
  }
  m.name = layer.name;
  m.label = layer.label;
  repair(m, colliders_for(posed, rig, lower), posed.surface.vertex_normals.to(at::kCPU), options);
  if (!m.ok()) {
    log_warn("garment mesh '", m.name, "' still fails its checks after ", m.repair_rounds,
             " repair rounds:", failures(m));
  }
  return m;
}

std::vector<GarmentMesh> extract_garment_meshes(const LayeredAvatar& avatar,
                                                std::vector<int> layer_indices,
                                                const model::PosedRig& posed,
                                                const model::BodyRig& rig,
                                                const GarmentMeshOptions& options) {
  std::sort(layer_indices.begin(), layer_indices.end());
  layer_indices.erase(std::unique(layer_indices.begin(), layer_indices.end()), layer_indices.end());
  std::vector<GarmentMesh> out;
  out.reserve(layer_indices.size());
  for (int i : layer_indices) {
    out.push_back(extract_garment_mesh(avatar, i, posed, rig, options, out));
  }
  return out;
}

void check_garment_mesh(GarmentMesh& mesh, const model::PosedRig& posed, const model::BodyRig& rig,
                        const std::vector<GarmentMesh>& lower, double min_clearance) {
  at::NoGradGuard no_grad;
  const at::Tensor n = posed.surface.vertex_normals.to(at::kCPU).index_select(0, mesh.body_vertex);
  run_checks(mesh, colliders_for(posed, rig, lower), n, min_clearance);
  finish(mesh);
}

std::vector<int> garment_layer_indices(const LayeredAvatar& avatar,
                                       const std::vector<std::string>& names) {
  std::vector<int> out;
  if (names.empty()) {
    for (int i = 0; i < static_cast<int>(avatar.layers.size()); ++i) {
      const int label = avatar.layers[i].label;
      if (label != kSkin && label != kHair) out.push_back(i);
    }
    return out;
  }
  for (const auto& name : names) {
    const int i = avatar.find(name);
    if (i < 0) {
      std::string known;
      for (const auto& l : avatar.layers) {
        if (!known.empty()) known += ", ";
        known += l.name;
      }
      throw Error("--layers", "the avatar has no layer '" + name + "' (layers: " + known + ")");
    }
    if (std::find(out.begin(), out.end(), i) == out.end()) out.push_back(i);
  }
  std::sort(out.begin(), out.end());
  return out;
}

io::SkinnedMesh skinned_garment(const GarmentMesh& mesh, const model::BodyRig& rig,
                                const model::PosedRig& bind) {
  require(bind.joint_transforms.defined(), "skinned garment",
          "the bind pose has no joint transforms (pose it with model::pose_rig)");
  io::SkinnedMesh s;
  s.name = mesh.name;
  s.vertices = mesh.vertices;
  s.faces = mesh.faces;
  s.normals = mesh.normals;
  s.colors = mesh.colors;
  const at::Tensor weights =
      rig.fine.skinning_weights().to(at::kCPU).index_select(0, mesh.body_vertex);
  const io::SkinWeights top = io::limit_skin_weights(weights, 4);
  s.joints = top.joints;
  s.weights = top.weights;
  s.parents = rig.fine.parents();
  s.joint_names = rig.fine.joint_names();
  for (std::size_t j = s.joint_names.size(); j < s.parents.size(); ++j) {
    s.joint_names.push_back("joint_" + std::to_string(j));
  }
  s.bind_transforms = bind.joint_transforms.detach().to(at::kCPU);
  return s;
}

}  // namespace dama::avatar
