#pragma once
// Triangle meshes in PLY and OBJ files. Readers throw dama::Error naming the file (and the
// line or element row); writers are atomic.
#include <ATen/core/Tensor.h>

#include <filesystem>

namespace dama::io {

struct MeshData {
  at::Tensor vertices;  // (V,3) float32
  at::Tensor faces;     // (F,3) int64, 0-based
  at::Tensor normals;   // (V,3) float32, undefined when absent
  at::Tensor colors;    // (V,3) float32 in [0,1], undefined when absent
};

// PLY, ascii or binary (either byte order). Element `vertex`: x y z, optional nx ny nz, optional
// red green blue (integer types are divided by 255, float types taken as [0,1]); element
// `face`: list `vertex_indices` (or `vertex_index`) of any integer types, polygons
// fan-triangulated. Other elements and properties are skipped. No face element → F = 0.
MeshData read_ply_mesh(const std::filesystem::path& path);
// Binary little-endian: float x y z [nx ny nz] [uchar red green blue]; face list uchar int.
void write_ply_mesh(const std::filesystem::path& path, const MeshData& mesh);

// OBJ: `v x y z [r g b]` (colours kept only when every vertex has them; values above 1 are
// taken as 0..255), `vn`, `f` with v, v/vt, v//vn, v/vt/vn corners and negative (relative)
// indices; polygons fan-triangulated. Normals are kept when every vertex gets one from the
// faces' vn references. Other statements (vt, o, g, s, usemtl, mtllib, l, ...) are ignored.
MeshData read_obj(const std::filesystem::path& path);
// `v x y z [r g b]`, `vn` when normals are present (faces then `f a//a b//b c//c`), 1-based.
void write_obj(const std::filesystem::path& path, const MeshData& mesh);

}  // namespace dama::io
