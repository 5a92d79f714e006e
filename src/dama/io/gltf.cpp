#include "dama/io/gltf.h"

#include <ATen/ATen.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/geometry/rotation.h"
#include "dama/geometry/trimesh.h"
#include "dama/io/image.h"
#include "dama/io/tensor_checks.h"

namespace fs = std::filesystem;

namespace dama::io {
namespace {

constexpr std::uint32_t kGlbMagic = 0x46546C67;   // "glTF"
constexpr std::uint32_t kJsonChunk = 0x4E4F534A;  // "JSON"
constexpr std::uint32_t kBinChunk = 0x004E4942;   // "BIN\0"
constexpr int kFloat = 5126, kUnsignedShort = 5123, kUnsignedInt = 5125;
constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963, kNoTarget = 0;

// Little-endian encoding, whatever the host's byte order.
void put_u32(std::string& out, std::uint32_t v) {
  for (int k = 0; k < 4; ++k) out.push_back(static_cast<char>((v >> (8 * k)) & 0xff));
}
void put_u16(std::string& out, std::uint16_t v) {
  out.push_back(static_cast<char>(v & 0xff));
  out.push_back(static_cast<char>(v >> 8));
}
void put_f32(std::string& out, float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  put_u32(out, u);
}

// The mesh's arrays on the CPU in the file's types, validated.
struct Arrays {
  at::Tensor vertices, normals, colors;  // (V,3) float32; colors may be undefined
  at::Tensor faces;                      // (F,3) int64
  at::Tensor joints;                     // (V,4) int64, 0 where the weight is 0
  at::Tensor weights;                    // (V,4) float32, rows summing to 1 in float32
  at::Tensor bind;                       // (J,4,4) float64
};

at::Tensor unit_normals(const at::Tensor& normals) {
  at::Tensor n = normals.to(at::kDouble);
  const at::Tensor len = n.norm(2, 1, true);
  const at::Tensor fallback = at::tensor({0.0, 0.0, 1.0}, at::kDouble).expand_as(n);
  n = at::where(len > 1e-12, n / len.clamp_min(1e-12), fallback);
  return n.to(at::kFloat).contiguous();
}

// Rows renormalised in float64, then the largest slot absorbs the float32 rounding.
at::Tensor normalised_weights(const at::Tensor& weights) {
  const at::Tensor w64 = weights.to(at::kDouble);
  at::Tensor w = (w64 / w64.sum(1, true)).to(at::kFloat).contiguous();
  float* p = w.data_ptr<float>();
  for (std::int64_t i = 0; i < w.size(0); ++i) {
    float* row = p + 4 * i;
    int big = 0;
    for (int k = 1; k < 4; ++k) big = row[k] > row[big] ? k : big;
    float rest = 0;
    for (int k = 0; k < 4; ++k) rest += k == big ? 0.f : row[k];
    row[big] = 1.f - rest;
  }
  return w;
}

void require_no_duplicate_joints(const at::Tensor& joints, const at::Tensor& weights,
                                 const std::string& source) {
  const std::int64_t* j = joints.data_ptr<std::int64_t>();
  const float* w = weights.data_ptr<float>();
  for (std::int64_t i = 0; i < joints.size(0); ++i) {
    for (int a = 0; a < 4; ++a) {
      for (int b = a + 1; b < 4; ++b) {
        require(!(w[4 * i + a] > 0 && w[4 * i + b] > 0 && j[4 * i + a] == j[4 * i + b]), source,
                "joints: vertex " + std::to_string(i) + " names joint " +
                    std::to_string(j[4 * i + a]) + " twice");
      }
    }
  }
}

// A triangle mesh on the CPU in the file's types, validated.
struct Geometry {
  at::Tensor vertices;  // (V,3) float32, finite, V in 1..2³²−1
  at::Tensor faces;     // (F,3) int64 in 0..V−1, F ≥ 1
};

// `what` prefixes every message ("" for the skinned mesh, "part K (name): " for a part).
Geometry checked_geometry(const at::Tensor& vertices, const at::Tensor& faces,
                          const std::string& source, const std::string& what) {
  detail::require_matrix(vertices, -1, 3, what + "vertices", source);
  const std::int64_t v = vertices.size(0);
  require(v > 0, source, what + "the mesh has no vertices");
  require(v <= std::numeric_limits<std::uint32_t>::max(), source, what + "too many vertices");
  detail::require_matrix(faces, -1, 3, what + "faces", source);
  require(faces.size(0) > 0, source, what + "the mesh has no faces");
  Geometry g;
  g.vertices = vertices.to(at::kCPU, at::kFloat).contiguous();
  require(at::isfinite(g.vertices).all().item<bool>(), source,
          what + "vertices are not all finite");
  g.faces = faces.to(at::kCPU, at::kLong).contiguous();
  require(g.faces.min().item<std::int64_t>() >= 0 && g.faces.max().item<std::int64_t>() < v, source,
          what + "faces reference vertices outside 0.." + std::to_string(v - 1));
  return g;
}

Arrays checked(const SkinnedMesh& m, const std::string& source) {
  const Geometry g = checked_geometry(m.vertices, m.faces, source, "");
  const std::int64_t v = g.vertices.size(0);
  const std::int64_t nj = static_cast<std::int64_t>(m.parents.size());
  detail::require_matrix(m.joints, v, 4, "joints", source);
  detail::require_matrix(m.weights, v, 4, "weights", source);
  require(nj > 0 && nj <= std::numeric_limits<std::uint16_t>::max(), source,
          "the skin needs 1..65535 joints, got " + std::to_string(nj));
  require(m.joint_names.size() == m.parents.size(), source,
          "joint_names and parents disagree on the joint count");
  for (std::int64_t j = 0; j < nj; ++j) {
    require(m.parents[j] >= -1 && m.parents[j] < j, source,
            "parents[" + std::to_string(j) + "] must be −1 or an earlier joint");
  }
  require(m.bind_transforms.defined() && m.bind_transforms.dim() == 3 &&
              m.bind_transforms.size(0) == nj && m.bind_transforms.size(1) == 4 &&
              m.bind_transforms.size(2) == 4,
          source, "bind_transforms must be (" + std::to_string(nj) + ",4,4)");

  Arrays a;
  a.vertices = g.vertices;
  a.faces = g.faces;
  if (m.normals.defined()) detail::require_matrix(m.normals, v, 3, "normals", source);
  a.normals = unit_normals(m.normals.defined() ? m.normals.to(at::kCPU)
                                               : geometry::vertex_normals(a.vertices, a.faces));
  if (m.colors.defined()) {
    detail::require_matrix(m.colors, v, 3, "colors", source);
    a.colors = m.colors.to(at::kCPU, at::kFloat).clamp(0, 1).contiguous();
  }
  const at::Tensor w = m.weights.to(at::kCPU, at::kFloat);
  require(at::isfinite(w).all().item<bool>() && (w >= 0).all().item<bool>(), source,
          "weights must be finite and non-negative");
  require(((w.sum(1) - 1).abs() < 1e-3).all().item<bool>(), source,
          "weights: every row must sum to 1");
  a.weights = normalised_weights(w);
  const at::Tensor j = m.joints.to(at::kCPU, at::kLong);
  require(j.min().item<std::int64_t>() >= 0 && j.max().item<std::int64_t>() < nj, source,
          "joints reference joints outside 0.." + std::to_string(nj - 1));
  a.joints = at::where(a.weights > 0, j, at::zeros_like(j)).contiguous();
  require_no_duplicate_joints(a.joints, a.weights, source);
  a.bind = m.bind_transforms.to(at::kCPU, at::kDouble).contiguous();
  require(at::isfinite(a.bind).all().item<bool>(), source, "bind_transforms are not all finite");
  const at::Tensor r = a.bind.slice(1, 0, 3).slice(2, 0, 3);
  const at::Tensor gram = at::matmul(r.transpose(1, 2), r) - at::eye(3, at::kDouble);
  require(gram.abs().max().item<double>() < 1e-3, source, "bind_transforms must be rigid");
  return a;
}

// The BIN chunk being built and the buffer views and accessors that describe it.
struct Buffers {
  std::string bin;
  Json views = Json::array();
  Json accessors = Json::array();

  // Appends `bytes` as a new 4-byte aligned buffer view; returns the view's index.
  int add_view(const std::string& bytes, int target) {
    while (bin.size() % 4) bin.push_back('\0');
    Json view = {{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", bytes.size()}};
    if (target != kNoTarget) view["target"] = target;
    bin += bytes;
    views.push_back(view);
    return static_cast<int>(views.size()) - 1;
  }
  int add_accessor(int view, int component, std::int64_t count, const char* type) {
    accessors.push_back(
        {{"bufferView", view}, {"componentType", component}, {"count", count}, {"type", type}});
    return static_cast<int>(accessors.size()) - 1;
  }
};

// values: (N,C) float32 contiguous; with_bounds adds the min/max the spec requires for POSITION.
int add_floats(Buffers& b, const at::Tensor& values, const char* type, int target,
               bool with_bounds = false) {
  std::string bytes;
  bytes.reserve(values.numel() * 4);
  const float* p = values.data_ptr<float>();
  for (std::int64_t i = 0; i < values.numel(); ++i) put_f32(bytes, p[i]);
  const int a = b.add_accessor(b.add_view(bytes, target), kFloat, values.size(0), type);
  if (with_bounds) {
    Json lo = Json::array(), hi = Json::array();
    const at::Tensor mins = std::get<0>(values.min(0)), maxs = std::get<0>(values.max(0));
    for (std::int64_t k = 0; k < values.size(1); ++k) {
      lo.push_back(static_cast<double>(mins[k].item<float>()));
      hi.push_back(static_cast<double>(maxs[k].item<float>()));
    }
    b.accessors[a]["min"] = lo;
    b.accessors[a]["max"] = hi;
  }
  return a;
}

int add_joints(Buffers& b, const at::Tensor& joints) {
  std::string bytes;
  const std::int64_t* p = joints.data_ptr<std::int64_t>();
  for (std::int64_t i = 0; i < joints.numel(); ++i) {
    put_u16(bytes, static_cast<std::uint16_t>(p[i]));
  }
  return b.add_accessor(b.add_view(bytes, kArrayBuffer), kUnsignedShort, joints.size(0), "VEC4");
}

int add_indices(Buffers& b, const at::Tensor& faces) {
  std::string bytes;
  const std::int64_t* p = faces.data_ptr<std::int64_t>();
  for (std::int64_t i = 0; i < faces.numel(); ++i) put_u32(bytes, static_cast<std::uint32_t>(p[i]));
  return b.add_accessor(b.add_view(bytes, kElementArrayBuffer), kUnsignedInt, faces.numel(),
                        "SCALAR");
}

// Inverse bind matrices (J,4,4) → column-major float32 MAT4s.
int add_inverse_binds(Buffers& b, const at::Tensor& bind) {
  const at::Tensor inv = at::linalg_inv(bind).transpose(1, 2).to(at::kFloat).contiguous();
  return add_floats(b, inv.view({bind.size(0), 16}), "MAT4", kNoTarget);
}

// One node per joint: local transform inverse(parent's bind) · own bind, as translation and
// rotation (x, y, z, w); children listed.
Json joint_nodes(const SkinnedMesh& m, const at::Tensor& bind) {
  const std::int64_t nj = bind.size(0);
  const at::Tensor inv = at::linalg_inv(bind);
  Json nodes = Json::array();
  for (std::int64_t j = 0; j < nj; ++j) {
    const std::int64_t p = m.parents[j];
    const at::Tensor local = p < 0 ? bind[j] : at::matmul(inv[p], bind[j]);
    const at::Tensor q = geometry::matrix_to_quat(local.slice(0, 0, 3).slice(1, 0, 3));
    const double w = q[0].item<double>(), x = q[1].item<double>(), y = q[2].item<double>(),
                 z = q[3].item<double>();
    const double s = (w < 0 ? -1.0 : 1.0) / std::sqrt(w * w + x * x + y * y + z * z);
    Json node = {
        {"name", m.joint_names[j]},
        {"translation",
         {local[0][3].item<double>(), local[1][3].item<double>(), local[2][3].item<double>()}}};
    if (std::abs(w * s - 1) > 1e-9) node["rotation"] = {x * s, y * s, z * s, w * s};
    nodes.push_back(node);
  }
  for (std::int64_t j = 0; j < nj; ++j) {
    if (m.parents[j] >= 0) nodes[static_cast<std::size_t>(m.parents[j])]["children"].push_back(j);
  }
  return nodes;
}

std::string glb_bytes(const Json& json, std::string bin) {
  std::string text = json.dump();
  while (text.size() % 4) text.push_back(' ');
  while (bin.size() % 4) bin.push_back('\0');
  std::string out;
  out.reserve(28 + text.size() + bin.size());
  put_u32(out, kGlbMagic);
  put_u32(out, 2);
  put_u32(out, static_cast<std::uint32_t>(12 + 8 + text.size() + 8 + bin.size()));
  put_u32(out, static_cast<std::uint32_t>(text.size()));
  put_u32(out, kJsonChunk);
  out += text;
  put_u32(out, static_cast<std::uint32_t>(bin.size()));
  put_u32(out, kBinChunk);
  out += bin;
  return out;
}

// POSITION (with bounds), NORMAL and, when `colors` is defined, COLOR_0; all (V,3) float32.
Json surface_attributes(Buffers& b, const at::Tensor& vertices, const at::Tensor& normals,
                        const at::Tensor& colors) {
  Json attributes = {{"POSITION", add_floats(b, vertices, "VEC3", kArrayBuffer, true)},
                     {"NORMAL", add_floats(b, normals, "VEC3", kArrayBuffer)}};
  if (colors.defined()) attributes["COLOR_0"] = add_floats(b, colors, "VEC3", kArrayBuffer);
  return attributes;
}

Json triangle_mesh(const std::string& name, const Json& attributes, int indices, int material) {
  return {
      {"name", name},
      {"primitives",
       {{{"attributes", attributes}, {"indices", indices}, {"material", material}, {"mode", 4}}}}};
}

Json plain_material(const std::string& name, const std::array<float, 4>& base_color,
                    double roughness) {
  Json factor = Json::array();
  for (const float c : base_color) factor.push_back(static_cast<double>(c));
  return {{"name", name},
          {"doubleSided", true},
          {"pbrMetallicRoughness",
           {{"baseColorFactor", factor}, {"metallicFactor", 0.0}, {"roughnessFactor", roughness}}}};
}

// Completes `json` with the buffer description and writes the GLB atomically.
void write_document(const fs::path& path, Json json, const Buffers& b) {
  json["asset"] = {{"version", "2.0"}, {"generator", "dama"}};
  json["accessors"] = b.accessors;
  json["bufferViews"] = b.views;
  json["buffers"] = {{{"byteLength", b.bin.size()}}};
  write_file_atomic(path, glb_bytes(json, b.bin));
}

// One part's arrays on the CPU in the file's types, validated.
struct PartArrays {
  Geometry geometry;
  at::Tensor normals;  // (V,3) float32 unit
  at::Tensor colors;   // (V,3) float32 in [0,1], or undefined
  at::Tensor uvs;      // (V,2) float32, or undefined
  std::string png;     // the encoded texture, or empty
};

PartArrays checked_part(const GlbPart& p, const std::string& source, const std::string& what) {
  PartArrays a;
  a.geometry = checked_geometry(p.vertices, p.faces, source, what);
  const at::Tensor& vertices = a.geometry.vertices;
  const std::int64_t v = vertices.size(0);
  a.normals = unit_normals(geometry::vertex_normals(vertices, a.geometry.faces));
  if (p.colors.defined()) {
    detail::require_matrix(p.colors, v, 3, what + "colors", source);
    const at::Tensor c = p.colors.to(at::kCPU, at::kFloat);
    require(at::isfinite(c).all().item<bool>(), source, what + "colors are not all finite");
    a.colors = c.clamp(0, 1).contiguous();
  }
  if (p.uvs.defined()) {
    detail::require_matrix(p.uvs, v, 2, what + "uvs", source);
    a.uvs = p.uvs.to(at::kCPU, at::kFloat).contiguous();
    require(at::isfinite(a.uvs).all().item<bool>(), source, what + "uvs are not all finite");
  }
  if (p.texture.defined()) {
    const at::Tensor& t = p.texture;
    require(t.dim() == 3 && t.size(0) > 0 && t.size(1) > 0 && t.size(2) == 3, source,
            what + "texture must be (H,W,3), got " + detail::sizes_text(t.sizes()));
    require(at::isFloatingType(t.scalar_type()), source,
            what + "texture must be float in [0,1], got " + at::toString(t.scalar_type()));
    require(at::isfinite(t).all().item<bool>(), source, what + "texture is not all finite");
    require(a.uvs.defined(), source, what + "texture needs uvs");
    a.png = encode_png(t);
  }
  for (const float c : p.base_color) {
    require(std::isfinite(c) && c >= 0 && c <= 1, source,
            what + "base_color components must be in [0,1]");
  }
  return a;
}

}  // namespace

SkinWeights limit_skin_weights(const at::Tensor& weights, int k) {
  require(weights.defined() && weights.dim() == 2 && weights.size(1) > 0, "skinning weights",
          "must be (V,J)");
  require(k >= 1, "skinning weights", "k must be at least 1");
  const at::Tensor w = weights.to(at::kCPU, at::kFloat);
  const std::int64_t kk = std::min<std::int64_t>(k, w.size(1));
  auto [values, index] = w.topk(kk, 1);
  values = values.clamp_min(0);
  const at::Tensor sum = values.sum(1, true);
  require((sum > 0).all().item<bool>(), "skinning weights", "a vertex has no positive weight");
  values = values / sum;
  index = at::where(values > 0, index, at::zeros_like(index));
  if (kk < k) {
    values = at::cat({values, at::zeros({w.size(0), k - kk}, at::kFloat)}, 1);
    index = at::cat({index, at::zeros({w.size(0), k - kk}, at::kLong)}, 1);
  }
  return {index.contiguous(), values.contiguous()};
}

void write_glb(const fs::path& path, const SkinnedMesh& mesh) {
  const std::string source = path.string();
  const Arrays a = checked(mesh, source);
  const std::int64_t nj = a.bind.size(0);

  Buffers b;
  Json attributes = surface_attributes(b, a.vertices, a.normals, a.colors);
  attributes["JOINTS_0"] = add_joints(b, a.joints);
  attributes["WEIGHTS_0"] = add_floats(b, a.weights, "VEC4", kArrayBuffer);
  const int indices = add_indices(b, a.faces);
  const int inverse_binds = add_inverse_binds(b, a.bind);

  Json nodes = joint_nodes(mesh, a.bind);
  nodes.push_back({{"name", mesh.name}, {"mesh", 0}, {"skin", 0}});
  Json scene_nodes = Json::array({nj});  // the skinned mesh node (a root, no transform of its own)
  Json joint_ids = Json::array();
  std::vector<std::int64_t> roots;
  for (std::int64_t j = 0; j < nj; ++j) {
    joint_ids.push_back(j);
    if (mesh.parents[j] < 0) roots.push_back(j);
  }
  for (auto r : roots) scene_nodes.push_back(r);
  Json skin = {{"name", "skeleton"}, {"inverseBindMatrices", inverse_binds}, {"joints", joint_ids}};
  if (roots.size() == 1) skin["skeleton"] = roots[0];

  const Json json = {{"scene", 0},
                     {"scenes", {{{"nodes", scene_nodes}}}},
                     {"nodes", nodes},
                     {"meshes", {triangle_mesh(mesh.name, attributes, indices, 0)}},
                     {"materials", {plain_material(mesh.name, {1, 1, 1, 1}, 0.9)}},
                     {"skins", {skin}}};
  write_document(path, json, b);
}

void write_parts_glb(const fs::path& path, const std::vector<GlbPart>& parts) {
  const std::string source = path.string();
  require(!parts.empty(), source, "parts: there are no parts to write");
  std::vector<PartArrays> arrays;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    arrays.push_back(
        checked_part(parts[i], source, "part " + std::to_string(i) + " (" + parts[i].name + "): "));
  }

  Buffers b;
  Json scene_nodes = Json::array(), nodes = Json::array(), meshes = Json::array(),
       materials = Json::array(), images = Json::array(), textures = Json::array();
  for (std::size_t i = 0; i < parts.size(); ++i) {
    const GlbPart& p = parts[i];
    const PartArrays& a = arrays[i];
    Json attributes = surface_attributes(b, a.geometry.vertices, a.normals, a.colors);
    if (a.uvs.defined()) attributes["TEXCOORD_0"] = add_floats(b, a.uvs, "VEC2", kArrayBuffer);
    const int indices = add_indices(b, a.geometry.faces);
    Json material = plain_material(p.material, p.base_color, 1.0);
    if (!a.png.empty()) {
      images.push_back({{"bufferView", b.add_view(a.png, kNoTarget)}, {"mimeType", "image/png"}});
      textures.push_back({{"sampler", 0}, {"source", images.size() - 1}});
      material["pbrMetallicRoughness"]["baseColorTexture"] = {{"index", textures.size() - 1}};
    }
    const int index = static_cast<int>(i);
    scene_nodes.push_back(index);
    nodes.push_back({{"name", p.name}, {"mesh", index}});
    meshes.push_back(triangle_mesh(p.name, attributes, indices, index));
    materials.push_back(material);
  }
  Json json = {{"scene", 0},
               {"scenes", {{{"nodes", scene_nodes}}}},
               {"nodes", nodes},
               {"meshes", meshes},
               {"materials", materials}};
  if (!images.empty()) {
    constexpr int kLinear = 9729;
    json["images"] = images;
    json["textures"] = textures;
    json["samplers"] = {{{"magFilter", kLinear}, {"minFilter", kLinear}}};
  }
  write_document(path, json, b);
}

}  // namespace dama::io
