#include "dama/importer/subject_mesh.h"

#include <ATen/ATen.h>

#include <assimp/material.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <assimp/Importer.hpp>
#include <cmath>
#include <map>

#include "dama/core/error.h"
#include "dama/geometry/trimesh.h"
#include "dama/io/image.h"
#include "dama/io/mesh_import.h"

namespace fs = std::filesystem;

namespace dama::importer {
namespace {

constexpr int64_t kMaxTextureSide = 2048;  // enough for the dataset's 512² views

// (H,W,C) float32 → (H,W,3): grey replicated, alpha dropped, at most kMaxTextureSide a side.
at::Tensor rgb_texture(at::Tensor image) {
  if (image.size(2) <= 2) image = image.narrow(2, 0, 1).expand({-1, -1, 3});
  image = image.narrow(2, 0, 3);
  const int64_t side = std::max(image.size(0), image.size(1));
  if (side > kMaxTextureSide) {
    const double s = static_cast<double>(kMaxTextureSide) / static_cast<double>(side);
    const int64_t h = std::max<int64_t>(1, std::lround(image.size(0) * s));
    const int64_t w = std::max<int64_t>(1, std::lround(image.size(1) * s));
    image = at::adaptive_avg_pool2d(image.permute({2, 0, 1}).unsqueeze(0), {h, w})
                .squeeze(0)
                .permute({1, 2, 0});
  }
  return image.contiguous();
}

// An embedded texture: compressed bytes (mHeight 0) or raw BGRA texels.
at::Tensor embedded_texture(const aiTexture& t, const std::string& source) {
  if (t.mHeight == 0) {
    const std::string bytes(reinterpret_cast<const char*>(t.pcData), t.mWidth);
    return io::decode_image(bytes, source);
  }
  at::Tensor out = at::empty({t.mHeight, t.mWidth, 3}, at::kFloat);
  float* p = out.data_ptr<float>();
  for (std::size_t i = 0; i < static_cast<std::size_t>(t.mWidth) * t.mHeight; ++i) {
    p[3 * i] = t.pcData[i].r / 255.f;
    p[3 * i + 1] = t.pcData[i].g / 255.f;
    p[3 * i + 2] = t.pcData[i].b / 255.f;
  }
  return out;
}

struct Reader {
  const aiScene& scene;
  SubjectMesh& out;
  std::map<std::string, int> texture_ids;  // by path as the material names it

  // Index into out.textures of the material's colour texture, −1 when it has none or it cannot
  // be read (a warning).
  int texture_of(const aiMaterial& material) {
    aiString path;
    if (material.GetTexture(aiTextureType_BASE_COLOR, 0, &path) != AI_SUCCESS &&
        material.GetTexture(aiTextureType_DIFFUSE, 0, &path) != AI_SUCCESS) {
      return -1;
    }
    const std::string key = path.C_Str();
    if (const auto it = texture_ids.find(key); it != texture_ids.end()) return it->second;
    int id = -1;
    try {
      at::Tensor image;
      if (const aiTexture* t = scene.GetEmbeddedTexture(key.c_str())) {
        image = embedded_texture(*t, out.source.string() + ": embedded texture " + key);
      } else {
        const fs::path file = out.source.parent_path() / key;
        require(fs::is_regular_file(file), file.string(), "texture file not found");
        image = io::read_image(file);
      }
      out.textures.push_back(rgb_texture(image));
      id = static_cast<int>(out.textures.size()) - 1;
    } catch (const Error& e) {
      out.warnings.push_back(std::string(e.what()) + "; using the material's base colour");
    }
    texture_ids[key] = id;
    return id;
  }

  static std::array<float, 3> base_color(const aiMaterial& material) {
    aiColor4D c(1, 1, 1, 1);
    if (material.Get(AI_MATKEY_BASE_COLOR, c) != AI_SUCCESS) {
      material.Get(AI_MATKEY_COLOR_DIFFUSE, c);
    }
    auto unit = [](float x) { return std::isfinite(x) ? std::clamp(x, 0.f, 1.f) : 1.f; };
    return {unit(c.r), unit(c.g), unit(c.b)};
  }

  void add_mesh(const aiMesh& m, const aiNode& node, const aiMatrix4x4& world) {
    Part part;
    part.node = node.mName.C_Str();
    part.mesh = m.mName.C_Str();
    const aiMaterial* material =
        m.mMaterialIndex < scene.mNumMaterials ? scene.mMaterials[m.mMaterialIndex] : nullptr;
    if (material) part.material = material->GetName().C_Str();

    std::vector<int64_t> faces;
    int64_t skipped = 0;
    for (unsigned f = 0; f < m.mNumFaces; ++f) {
      const aiFace& face = m.mFaces[f];
      if (face.mNumIndices != 3) {
        ++skipped;
        continue;
      }
      for (int k = 0; k < 3; ++k) faces.push_back(face.mIndices[k]);
    }
    if (skipped > 0) {
      out.warnings.push_back(part.name() + ": " + std::to_string(skipped) +
                             " points or lines skipped");
    }
    if (faces.empty()) return;

    const int64_t nv = m.mNumVertices;
    part.vertices = at::empty({nv, 3}, at::kFloat);
    float* v = part.vertices.data_ptr<float>();
    for (int64_t i = 0; i < nv; ++i) {
      const aiVector3D p = world * m.mVertices[i];
      v[3 * i] = p.x, v[3 * i + 1] = p.y, v[3 * i + 2] = p.z;
    }
    part.faces = at::tensor(faces, at::kLong).view({-1, 3}).clone();
    if (m.HasNormals()) {
      aiMatrix3x3 normal_matrix(world);
      normal_matrix.Inverse().Transpose();
      part.normals = at::empty({nv, 3}, at::kFloat);
      float* n = part.normals.data_ptr<float>();
      for (int64_t i = 0; i < nv; ++i) {
        aiVector3D q = normal_matrix * m.mNormals[i];
        const float len = q.Length();
        q = len > 1e-12f ? q / len : aiVector3D(0, 0, 1);
        n[3 * i] = q.x, n[3 * i + 1] = q.y, n[3 * i + 2] = q.z;
      }
    }
    const std::array<float, 3> base =
        material ? base_color(*material) : std::array<float, 3>{1, 1, 1};
    part.texture = material && m.HasTextureCoords(0) ? texture_of(*material) : -1;
    part.colors = at::tensor({base[0], base[1], base[2]}, at::kFloat).repeat({nv, 1});
    if (part.texture >= 0) {
      part.uvs = at::empty({nv, 2}, at::kFloat);
      float* uv = part.uvs.data_ptr<float>();
      for (int64_t i = 0; i < nv; ++i) {
        uv[2 * i] = m.mTextureCoords[0][i].x, uv[2 * i + 1] = m.mTextureCoords[0][i].y;
      }
    } else if (m.HasVertexColors(0)) {
      float* c = part.colors.data_ptr<float>();
      for (int64_t i = 0; i < nv; ++i) {
        const aiColor4D& vc = m.mColors[0][i];
        c[3 * i] *= std::clamp(vc.r, 0.f, 1.f);
        c[3 * i + 1] *= std::clamp(vc.g, 0.f, 1.f);
        c[3 * i + 2] *= std::clamp(vc.b, 0.f, 1.f);
      }
    }
    require(at::isfinite(part.vertices).all().item<bool>(), out.source.string(),
            part.name() + ": vertex positions are not all finite");
    out.parts.push_back(std::move(part));
  }

  void visit(const aiNode& node, const aiMatrix4x4& parent) {
    const aiMatrix4x4 world = parent * node.mTransformation;
    for (unsigned i = 0; i < node.mNumMeshes; ++i) {
      if (node.mMeshes[i] < scene.mNumMeshes)
        add_mesh(*scene.mMeshes[node.mMeshes[i]], node, world);
    }
    for (unsigned c = 0; c < node.mNumChildren; ++c) visit(*node.mChildren[c], world);
  }
};

}  // namespace

std::string Part::name() const {
  std::string n = node.empty() ? "(unnamed node)" : node;
  if (!mesh.empty() && mesh != node) n += "/" + mesh;
  if (!material.empty()) n += " [" + material + "]";
  return n;
}

int64_t SubjectMesh::num_faces() const {
  int64_t n = 0;
  for (const Part& p : parts) n += p.faces.size(0);
  return n;
}

int64_t SubjectMesh::num_vertices() const {
  int64_t n = 0;
  for (const Part& p : parts) n += p.vertices.size(0);
  return n;
}

SubjectMesh read_subject_mesh(const fs::path& path) {
  const std::string source = path.string();
  std::error_code ec;
  require(fs::is_regular_file(path, ec), source, "file not found");
  // FlipUVs: every format's texture origin becomes the top-left texel, as the renderer wants.
  const unsigned flags = aiProcess_Triangulate | aiProcess_JoinIdenticalVertices |
                         aiProcess_FlipUVs | aiProcess_ValidateDataStructure;
  Assimp::Importer importer;
  io::read_only_as_its_extension(importer, path);
  io::require_assimp_survives(path, flags);
  const aiScene* scene = importer.ReadFile(source, flags);
  require(scene != nullptr && !(scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE) && scene->mRootNode,
          source, std::string("assimp cannot read it: ") + importer.GetErrorString());
  SubjectMesh out;
  out.source = path;
  Reader reader{*scene, out, {}};
  reader.visit(*scene->mRootNode, aiMatrix4x4());
  require(!out.parts.empty(), source, "the file holds no triangle mesh");
  return out;
}

namespace {

// One texture of the atlas: its rows [row, row + h) inside a one-texel replicated border.
struct Tile {
  int64_t row = 0, height = 0, width = 0;
};

}  // namespace

MergedMesh merge_parts(const SubjectMesh& subject) {
  MergedMesh m;
  std::vector<at::Tensor> vertices, faces, colors, normals;
  bool all_normals = true;
  int64_t nv = 0, nf = 0;
  for (const Part& p : subject.parts) {
    m.part_start.push_back(nf);
    vertices.push_back(p.vertices);
    faces.push_back(p.faces + nv);
    colors.push_back(p.colors);
    all_normals = all_normals && p.normals.defined();
    if (p.normals.defined()) normals.push_back(p.normals);
    nv += p.vertices.size(0);
    nf += p.faces.size(0);
  }
  m.part_start.push_back(nf);
  m.vertices = at::cat(vertices).contiguous();
  m.faces = at::cat(faces).contiguous();
  m.colors = at::cat(colors).contiguous();
  if (all_normals) m.normals = at::cat(normals).contiguous();

  bool textured = false;
  for (const Part& p : subject.parts) textured = textured || p.texture >= 0;
  if (!textured) return m;

  // Atlas: each texture with a replicated one-texel border, stacked; a white tile last.
  std::vector<Tile> tiles;
  std::vector<at::Tensor> padded;
  int64_t rows = 0, width = 4;
  for (const at::Tensor& t : subject.textures) {
    const at::Tensor chw = t.permute({2, 0, 1}).unsqueeze(0);
    padded.push_back(at::replication_pad2d(chw, {1, 1, 1, 1}).squeeze(0).permute({1, 2, 0}));
    tiles.push_back({rows + 1, t.size(0), t.size(1)});
    rows += t.size(0) + 2;
    width = std::max(width, t.size(1) + 2);
  }
  const int64_t white_row = rows;
  rows += 4;
  m.texture = at::ones({rows, width, 3}, at::kFloat);
  for (std::size_t k = 0; k < padded.size(); ++k) {
    m.texture.narrow(0, tiles[k].row - 1, padded[k].size(0))
        .narrow(1, 0, padded[k].size(1))
        .copy_(padded[k]);
  }
  const float white_u = 2.f / static_cast<float>(width);
  const float white_v = static_cast<float>(white_row + 2) / static_cast<float>(rows);

  m.face_uvs = at::empty({nf, 3, 2}, at::kFloat);
  float* out = m.face_uvs.data_ptr<float>();
  for (std::size_t k = 0; k < subject.parts.size(); ++k) {
    const Part& p = subject.parts[k];
    const int64_t* f = p.faces.data_ptr<int64_t>();
    for (int64_t i = 0; i < p.faces.size(0); ++i) {
      float* corner = out + 6 * (m.part_start[k] + i);
      if (p.texture < 0) {
        for (int c = 0; c < 3; ++c) corner[2 * c] = white_u, corner[2 * c + 1] = white_v;
        continue;
      }
      const Tile& tile = tiles[static_cast<std::size_t>(p.texture)];
      const float* uv = p.uvs.data_ptr<float>();
      // A repeated texture: a face outside [0,1] is shifted into the first repetition.
      float shift[2];
      for (int d = 0; d < 2; ++d) {
        float lo = INFINITY, hi = -INFINITY;
        for (int c = 0; c < 3; ++c) {
          lo = std::min(lo, uv[2 * f[3 * i + c] + d]);
          hi = std::max(hi, uv[2 * f[3 * i + c] + d]);
        }
        shift[d] = std::isfinite(lo) && (lo < 0.f || hi > 1.f) ? std::floor(lo) : 0.f;
      }
      for (int c = 0; c < 3; ++c) {
        auto unit = [](float x) { return std::isfinite(x) ? std::clamp(x, 0.f, 1.f) : 0.f; };
        const float u = unit(uv[2 * f[3 * i + c]] - shift[0]);
        const float v = unit(uv[2 * f[3 * i + c] + 1] - shift[1]);
        corner[2 * c] = (1.f + u * static_cast<float>(tile.width)) / static_cast<float>(width);
        corner[2 * c + 1] = (static_cast<float>(tile.row) + v * static_cast<float>(tile.height)) /
                            static_cast<float>(rows);
      }
    }
  }
  return m;
}

}  // namespace dama::importer
