#include "dama/io/mesh_import.h"

#include <ATen/ATen.h>
#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>

#include <array>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <optional>
#include <set>
#include <vector>

#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/io/assimp_importers.h"

namespace fs = std::filesystem;

// Defined by the sanitizer runtimes only (a fuzzing or sanitizer build); null elsewhere.
extern "C" void __sanitizer_set_death_callback(  // NOLINT(bugprone-reserved-identifier)
    void (*callback)()) __attribute__((weak));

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
  out.faces = at::empty({out.num_faces, 3}, at::kLong);
  int64_t* corner = out.faces.data_ptr<int64_t>();
  for (unsigned f = 0; f < m.mNumFaces; ++f) {
    if (m.mFaces[f].mNumIndices != 3) continue;
    for (int k = 0; k < 3; ++k) *corner++ = m.mFaces[f].mIndices[k];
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

// A crash of the probe is the outcome it exists to catch. The handlers it inherited would report it
// as a finding: a fuzzer's would keep the input as a crash of dama's, a sanitizer's would print it.
void let_the_probe_die_quietly() {
  for (const int sig : {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT}) std::signal(sig, SIG_DFL);
  if (__sanitizer_set_death_callback) __sanitizer_set_death_callback(nullptr);
  const int null = open("/dev/null", O_WRONLY);
  if (null >= 0) {
    dup2(null, STDOUT_FILENO);
    dup2(null, STDERR_FILENO);
  }
}

// The little-endian uint32 at `at` of `bytes`.
std::uint64_t u32_at(const std::array<unsigned char, 20>& bytes, std::size_t at) {
  return bytes[at] | bytes[at + 1] << 8 | bytes[at + 2] << 16 |
         static_cast<std::uint64_t>(bytes[at + 3]) << 24;
}

AssimpProbe assimp_probe = probe_assimp_in_a_fork;

// The JSON of a glTF file: all of a .gltf, the first chunk of a binary glTF 2.0 (when it is the
// JSON chunk); nullopt for other files and for JSON that does not parse.
std::optional<Json> gltf_json(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::array<unsigned char, 20> head{};
  in.read(reinterpret_cast<char*>(head.data()), head.size());
  const bool binary = in.gcount() >= 4 && std::string(head.begin(), head.begin() + 4) == "glTF";
  std::string text;
  if (binary) {
    if (in.gcount() < 20 || std::string(head.begin() + 16, head.end()) != "JSON") {
      return std::nullopt;
    }
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    text.resize(std::min<std::uint64_t>(text.size(), u32_at(head, 12)));
  } else if (assimp_extension(path.string()) == "gltf") {
    in.clear();
    in.seekg(0);
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  } else {
    return std::nullopt;
  }
  // Parsed as assimp's rapidjson reads it: up to the first NUL byte, bytes of any encoding in
  // strings (they are not its structure), and a key twice in an object is refused, since each
  // parser would take another of the two.
  text.resize(std::min(text.find('\0'), text.size()));
  for (char& c : text) {
    if (static_cast<unsigned char>(c) >= 0x80) c = '?';
  }
  std::vector<std::set<std::string>> keys;
  std::string twice;
  const auto no_key_twice = [&](int, nlohmann::detail::parse_event_t event, Json& parsed) {
    using Event = nlohmann::detail::parse_event_t;
    if (event == Event::object_start) keys.emplace_back();
    if (event == Event::object_end && !keys.empty()) keys.pop_back();
    if (event == Event::key && !keys.empty() &&
        !keys.back().insert(parsed.get<std::string>()).second) {
      twice = parsed.get<std::string>();
    }
    return true;
  };
  Json j = Json::parse(text, no_key_twice, /*allow_exceptions=*/false);
  if (j.is_discarded()) return std::nullopt;
  require(twice.empty(), path.string(),
          "glTF JSON has the key '" + twice + "' twice in one object: it is malformed");
  return j;
}

// The count of accessor `index` of `gltf`, as assimp reads it (0 when it is no unsigned
// integer); nullopt when `index` names no accessor.
std::optional<std::uint64_t> accessor_count(const Json& gltf, const Json& index) {
  if (!index.is_number_unsigned() || !gltf.contains("accessors") || !gltf["accessors"].is_array()) {
    return std::nullopt;
  }
  const auto i = index.get<std::uint64_t>();
  if (i >= gltf["accessors"].size() || !gltf["accessors"][i].is_object()) return std::nullopt;
  const Json& accessor = gltf["accessors"][i];
  if (!accessor.contains("count") || !accessor["count"].is_number_unsigned()) return 0;
  return accessor["count"].get<std::uint64_t>();
}

// The vertex count a primitive's faces are made of, as assimp takes it: its indices' count, else
// its positions' count, else 0.
std::uint64_t primitive_vertex_count(const Json& gltf, const Json& primitive) {
  if (primitive.contains("indices")) {
    if (const auto n = accessor_count(gltf, primitive["indices"])) return *n;
  }
  if (primitive.contains("attributes") && primitive["attributes"].is_object() &&
      primitive["attributes"].contains("POSITION")) {
    if (const auto n = accessor_count(gltf, primitive["attributes"]["POSITION"])) return *n;
  }
  return 0;
}

}  // namespace

void require_glb_lengths_fit(const fs::path& path) {
  const std::string source = path.string();
  std::ifstream in(path, std::ios::binary);
  std::array<unsigned char, 20> head{};
  in.read(reinterpret_cast<char*>(head.data()), head.size());
  if (in.gcount() < 12 || std::string(head.begin(), head.begin() + 4) != "glTF") return;
  std::error_code ec;
  const std::uint64_t size = fs::file_size(path, ec);
  if (ec) return;  // the reader names what is wrong with the file
  const std::uint64_t length = u32_at(head, 8);
  require(length <= size, source,
          "binary glTF header declares " + std::to_string(length) + " bytes, the file has " +
              std::to_string(size) + ": it is truncated or malformed");
  const auto require_fits = [&](const std::string& what, std::uint64_t end, std::uint64_t limit) {
    require(end <= limit, source,
            "binary glTF " + what + " ends at byte " + std::to_string(end) + ", beyond the " +
                std::to_string(limit) + " bytes of the " +
                (limit == size ? "file" : "length its header declares") +
                ": it is truncated or malformed");
  };
  if (in.gcount() < 20) return;  // assimp cannot read a chunk header and refuses the file
  // assimp reads and zeroes the JSON (glTF 1.0: the content) whatever the header's length says,
  // then a glTF 1.0 body from the content's end, rounded up to 4 bytes, to the declared length
  // (an unsigned difference), and a glTF 2.0 BIN chunk where the declared length holds its header.
  const std::uint64_t json_end = 20 + u32_at(head, 12);
  require_fits(u32_at(head, 4) == 1 ? "content" : "JSON chunk", json_end, size);
  const std::uint64_t padded = (json_end + 3) / 4 * 4;
  if (u32_at(head, 4) == 1) {
    require_fits("content, padded to 4 bytes,", padded, length);
    return;
  }
  if (length < padded + 8) return;
  in.clear();
  in.seekg(static_cast<std::streamoff>(padded));
  in.read(reinterpret_cast<char*>(head.data()), 4);
  if (in.gcount() < 4) return;
  require_fits("BIN chunk", padded + 8 + u32_at(head, 0), length);
}

void require_gltf_strips_have_vertices(const fs::path& path) {
  const std::optional<Json> gltf = gltf_json(path);
  if (!gltf || !gltf->is_object() || !gltf->contains("meshes") || !(*gltf)["meshes"].is_array()) {
    return;
  }
  const auto& meshes = (*gltf)["meshes"];
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    if (!meshes[m].is_object() || !meshes[m].contains("primitives") ||
        !meshes[m]["primitives"].is_array()) {
      continue;
    }
    const auto& primitives = meshes[m]["primitives"];
    for (std::size_t p = 0; p < primitives.size(); ++p) {
      const Json& primitive = primitives[p];
      if (!primitive.is_object() || !primitive.contains("mode") ||
          !primitive["mode"].is_number_integer()) {
        continue;  // triangles by default
      }
      const auto mode = primitive["mode"].get<std::int64_t>();
      const bool lines = mode == 2 || mode == 3;      // LINE_LOOP, LINE_STRIP
      const bool triangles = mode == 5 || mode == 6;  // TRIANGLE_STRIP, TRIANGLE_FAN
      if (!lines && !triangles) continue;
      const std::uint64_t least = lines ? 2 : 3;
      const std::uint64_t n = primitive_vertex_count(*gltf, primitive);
      require(n >= least, path.string(),
              "glTF mesh " + std::to_string(m) + " primitive " + std::to_string(p) + ": a " +
                  (mode == 2   ? "line loop"
                   : mode == 3 ? "line strip"
                   : mode == 5 ? "triangle strip"
                               : "triangle fan") +
                  " of " + std::to_string(n) + " vertices (fewer than " + std::to_string(least) +
                  "): it is malformed");
    }
  }
}

void read_only_as_its_extension(Assimp::Importer& importer, const fs::path& path) {
  const std::string ext = assimp_extension(path.string());
  require(keep_importers_of(importer, ext) > 0, path.string(),
          (ext.empty() ? std::string("a mesh file needs an extension")
                       : "assimp reads no '." + ext + "' files: the extension must be one") +
              " that names the file's format (.glb, .gltf, .obj, .ply, .fbx, .dae, .zae, ...)");
}

int probe_assimp_in_a_fork(const fs::path& path, unsigned int flags) {
  std::fflush(nullptr);  // nothing buffered is written twice by the child
  const pid_t child = fork();
  if (child < 0) return 0;
  if (child == 0) {
    let_the_probe_die_quietly();
    Assimp::Importer importer;
    keep_importers_of(importer, assimp_extension(path.string()));
    importer.ReadFile(path.c_str(), flags);
    _exit(0);  // whether assimp read it or refused it: the real read reports that
  }
  int status = 0;
  while (waitpid(child, &status, 0) < 0 && errno == EINTR) {
  }
  return status;
}

void set_assimp_probe(AssimpProbe probe) {
  assimp_probe = probe ? probe : probe_assimp_in_a_fork;
}

void require_assimp_survives(const fs::path& path, unsigned int flags) {
  require_glb_lengths_fit(path);
  require_gltf_strips_have_vertices(path);
  const int status = assimp_probe(path, flags);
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
  Assimp::Importer importer;
  read_only_as_its_extension(importer, path);
  require_assimp_survives(path, flags);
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
