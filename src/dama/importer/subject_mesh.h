#pragma once
// A clothed subject read from a mesh file (glTF 2.0 / GLB, OBJ + MTL, PLY, and the other formats
// assimp reads) as named parts: one part per mesh primitive instanced by a scene node, with the
// node transforms applied, in the file's units and axes.
//
// Colours (glTF's rule, base colour × texture × vertex colour, for every format):
//   - a part with a texture (embedded, or a file beside the mesh) is coloured by it times the
//     material's base colour; its vertex colours are ignored (OBJ/PLY writers often store the
//     texture's colours in them too);
//   - otherwise by its vertex colours times the base colour, or by the base colour alone.
// A texture file that is missing or unreadable is a warning: the part takes its base colour.
// Skinned meshes are taken in their bind pose (what assimp reads); animations are ignored.
#include <ATen/core/Tensor.h>

#include <array>
#include <filesystem>
#include <string>
#include <vector>

namespace dama::importer {

struct Part {
  std::string node, mesh, material;  // names as in the file ("" when unnamed)
  at::Tensor vertices;               // (V,3) float32, node transforms applied
  at::Tensor faces;                  // (F,3) int64 into vertices, file order
  at::Tensor normals;                // (V,3) float32 unit normals, or undefined
  at::Tensor colors;                 // (V,3) float32 [0,1]: vertex colour × base colour
  at::Tensor uvs;                    // (V,2) float32, (0,0) = top-left texel; with a texture only
  int texture = -1;                  // index into SubjectMesh::textures, −1 = none
  std::string name() const;          // "node/mesh [material]" for tables and messages
};

struct SubjectMesh {
  std::filesystem::path source;
  std::vector<Part> parts;            // meshes in file order, faces in file order within each
  std::vector<at::Tensor> textures;   // (H,W,3) float32 [0,1]
  std::vector<std::string> warnings;  // missing textures, skipped primitives, ...
  int64_t num_faces() const;
  int64_t num_vertices() const;
};

// Reads `path` (triangulated; points and lines are skipped with a warning). Throws dama::Error
// naming the file when it is missing, unreadable, or holds no triangle.
SubjectMesh read_subject_mesh(const std::filesystem::path& path);

// The whole subject as one mesh for the renderer: vertices (V,3), faces (F,3) in part order,
// colours (V,3), and, when any part is textured, one atlas (H,W,3) with per-corner uvs (F,3,2):
// the parts' textures stacked with replicated borders, untextured parts mapped to a white texel.
struct MergedMesh {
  at::Tensor vertices, faces, colors, normals;  // normals undefined unless every part has them
  at::Tensor face_uvs, texture;                 // undefined when no part is textured
  std::vector<int64_t> part_start;              // first face of each part; last = F
};
MergedMesh merge_parts(const SubjectMesh& subject);

}  // namespace dama::importer
