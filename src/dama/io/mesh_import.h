#pragma once
// A summary of a mesh file read with assimp (any format it knows: glTF/GLB, FBX, OBJ, PLY, ...),
// enough to check what another tool will see in a file: meshes, triangles, bones and weights.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace Assimp {
class Importer;
}

namespace dama::io {

struct ImportedMesh {
  std::string name;
  int64_t num_vertices = 0;
  int64_t num_faces = 0;  // after triangulation
  bool has_normals = false;
  bool has_colors = false;
  std::vector<std::string> bone_names;  // one per bone
  at::Tensor bone_weight_sums;          // (V) float32 sum of all bone weights on each vertex
  at::Tensor vertices;                  // (V,3) float32 as imported
  at::Tensor faces;                     // (num_faces,3) int64 the triangles' vertex indices
};

struct ImportedScene {
  std::vector<ImportedMesh> meshes;
  int64_t num_nodes = 0;  // nodes of the scene graph, root included
  int64_t num_materials = 0;
};

// Reads `path` with triangulation only (vertices are not merged). Throws dama::Error naming the
// file when it is missing or assimp cannot read it.
ImportedScene import_scene(const std::filesystem::path& path);

// Throws dama::Error naming `path` when it is binary glTF (it starts with "glTF") whose header,
// JSON chunk or content, or BIN chunk or body declares more bytes than the file holds (the BIN
// chunk and the glTF 1.0 body: than the header declares), each where assimp reads it. assimp
// allocates and zeroes a chunk's declared length before reading it: a 22 KB file declaring a
// 998 MB JSON chunk (found by fuzzing) cost a gigabyte and seconds before its refusal, and so did
// a 16 MB one in a file whose header declares 0 bytes (found by fuzzing again).
void require_glb_lengths_fit(const std::filesystem::path& path);

// Throws dama::Error naming `path` when it is glTF (a .gltf file, or binary glTF) with a line
// strip or loop of fewer than 2 vertices, or a triangle strip or fan of fewer than 3. assimp 5.2
// counts their segments or triangles as n − 1 or n − 2 in unsigned arithmetic: a strip of no
// vertices asked for 4,294,967,295 faces (64 GB; found by fuzzing). The JSON is read as assimp
// reads it (up to a NUL byte, strings in any encoding); a key twice in one object is refused, and
// JSON that does not parse is left to assimp, which refuses it.
void require_gltf_strips_have_vertices(const std::filesystem::path& path);

// Leaves `importer` only the importers that list `path`'s extension (io/assimp_importers.h says
// why); throws dama::Error naming the file when assimp has none for it.
void read_only_as_its_extension(Assimp::Importer& importer, const std::filesystem::path& path);

// Checks require_glb_lengths_fit and require_gltf_strips_have_vertices, then has assimp read `path`
// with `flags` (aiPostProcessSteps), with the importers of its extension only, once in a child
// process, and throws dama::Error naming the file when that child crashed: some malformed files
// crash assimp itself (Debian's 5.2: a glTF skin without inverseBindMatrices, found by fuzzing),
// and dama reads every mesh file through this first so that such a file is a clear refusal, not a
// crash of dama.
void require_assimp_survives(const std::filesystem::path& path, unsigned int flags);

// How require_assimp_survives has assimp read `path` with `flags` in another process: returns how
// that process ended, as a waitpid status (0 when it could not be started: the read itself
// follows). The default forks this process. A fork copies the forking process's page tables, so a
// large process that probes many files (the glTF fuzz target, ~300 MB under AddressSanitizer)
// installs one that asks a small server to fork instead. nullptr restores the default.
using AssimpProbe = int (*)(const std::filesystem::path& path, unsigned int flags);
void set_assimp_probe(AssimpProbe probe);

// The default probe: a fork of this process reads `path` and exits.
int probe_assimp_in_a_fork(const std::filesystem::path& path, unsigned int flags);

}  // namespace dama::io
