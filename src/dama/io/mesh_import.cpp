#include "dama/io/mesh_import.h"

#include <ATen/ATen.h>
#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>

#include <cerrno>
#include <cstdio>

#include "dama/core/error.h"

namespace fs = std::filesystem;

namespace dama::io {
namespace {

std::int64_t count_nodes(const aiNode* node) {
  if (!node) return 0;
  std::int64_t n = 1;
  for (unsigned i = 0; i < node->mNumChildren; ++i) n += count_nodes(node->mChildren[i]);
  return n;
}

ImportedMesh summarise(const aiMesh& m) {
  ImportedMesh out;
  out.name = m.mName.C_Str();
  out.num_vertices = m.mNumVertices;
  for (unsigned f = 0; f < m.mNumFaces; ++f) out.num_faces += m.mFaces[f].mNumIndices == 3;
  out.has_normals = m.HasNormals();
  out.has_colors = m.HasVertexColors(0);
  out.vertices = at::empty({out.num_vertices, 3}, at::kFloat);
  float* v = out.vertices.data_ptr<float>();
  for (std::size_t i = 0; i < m.mNumVertices; ++i) {
    v[3 * i] = m.mVertices[i].x;
    v[3 * i + 1] = m.mVertices[i].y;
    v[3 * i + 2] = m.mVertices[i].z;
  }
  out.bone_weight_sums = at::zeros({out.num_vertices}, at::kFloat);
  float* sums = out.bone_weight_sums.data_ptr<float>();
  for (unsigned b = 0; b < m.mNumBones; ++b) {
    const aiBone* bone = m.mBones[b];
    out.bone_names.emplace_back(bone->mName.C_Str());
    for (unsigned w = 0; w < bone->mNumWeights; ++w) {
      const aiVertexWeight& vw = bone->mWeights[w];
      if (vw.mVertexId < m.mNumVertices) sums[vw.mVertexId] += vw.mWeight;
    }
  }
  return out;
}

}  // namespace

void require_assimp_survives(const fs::path& path, unsigned int flags) {
  std::fflush(nullptr);  // nothing buffered is written twice by the child
  const pid_t child = fork();
  if (child < 0) return;  // no probe possible: the read itself follows
  if (child == 0) {
    // What a crashing child prints (a sanitizer's report) is not dama's message.
    const int null = open("/dev/null", O_WRONLY);
    if (null >= 0) {
      dup2(null, STDOUT_FILENO);
      dup2(null, STDERR_FILENO);
    }
    Assimp::Importer importer;
    importer.ReadFile(path.c_str(), flags);
    _exit(0);  // whether assimp read it or refused it: the real read reports that
  }
  int status = 0;
  while (waitpid(child, &status, 0) < 0 && errno == EINTR) {
  }
  const bool crashed = WIFSIGNALED(status) || (WIFEXITED(status) && WEXITSTATUS(status) != 0);
  require(!crashed, path.string(),
          "the mesh reader (assimp) crashed on this file" +
              (WIFSIGNALED(status) ? " (signal " + std::to_string(WTERMSIG(status)) + ")"
                                   : std::string()) +
              ": it is malformed");
}

ImportedScene import_scene(const fs::path& path) {
  const std::string source = path.string();
  std::error_code ec;
  require(fs::is_regular_file(path, ec), source, "file not found");
  const unsigned flags = aiProcess_Triangulate | aiProcess_ValidateDataStructure;
  require_assimp_survives(path, flags);
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(source, flags);
  require(scene != nullptr && !(scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE), source,
          std::string("assimp cannot read it: ") + importer.GetErrorString());
  ImportedScene out;
  for (unsigned i = 0; i < scene->mNumMeshes; ++i) {
    out.meshes.push_back(summarise(*scene->mMeshes[i]));
  }
  out.num_nodes = count_nodes(scene->mRootNode);
  out.num_materials = scene->mNumMaterials;
  return out;
}

}  // namespace dama::io
