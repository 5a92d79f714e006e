// PLY (meshes, generic access, splats), OBJ and multi-part GLB: round trips, hand-built inputs,
// bad input.
#include <ATen/ATen.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <assimp/Importer.hpp>
#include <cmath>
#include <csignal>
#include <cstring>
#include <map>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/io/assimp_importers.h"
#include "dama/io/gltf.h"
#include "dama/io/image.h"
#include "dama/io/mesh_import.h"
#include "dama/io/mesh_io.h"
#include "dama/io/ply.h"
#include "dama/io/splat_ply.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace dama;

namespace {

// A tetrahedron with normals and colours on the 8-bit grid.
io::MeshData tetrahedron() {
  io::MeshData m;
  m.vertices =
      at::tensor({0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.25f}).view({4, 3});
  m.faces = at::tensor({0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3}, at::kLong).view({4, 3});
  m.normals =
      at::tensor({-1.f, -1.f, -1.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f}).view({4, 3});
  m.colors = at::tensor({0.f, 51.f, 102.f, 153.f, 204.f, 255.f, 10.f, 20.f, 30.f, 255.f, 0.f, 7.f})
                 .view({4, 3}) /
             255.0f;
  return m;
}

// Builds binary PLY bodies with a chosen byte order.
class Bytes {
 public:
  explicit Bytes(bool big_endian) : big_(big_endian) {}
  template <typename T>
  Bytes& put(T v) {
    char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if (big_) std::reverse(b, b + sizeof(T));
    data_.append(b, sizeof(T));
    return *this;
  }
  const std::string& str() const { return data_; }

 private:
  bool big_;
  std::string data_;
};

// Two quads sharing an edge, written with doubles, int list counts, uint indices and
// properties the reader must skip (including a list in the vertex element and a trailing
// element after the faces).
std::string binary_quads(bool big_endian) {
  std::string header = std::string("ply\nformat ") +
                       (big_endian ? "binary_big_endian" : "binary_little_endian") +
                       " 1.0\n"
                       "comment hand-built\n"
                       "element camera 1\nproperty float view\n"
                       "element vertex 6\n"
                       "property double x\nproperty double y\nproperty double z\n"
                       "property float confidence\n"
                       "property list uchar float extra\n"
                       "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                       "element face 2\n"
                       "property list int uint vertex_indices\nproperty ushort flags\n"
                       "element edge 1\nproperty int vertex1\nproperty int vertex2\n"
                       "end_header\n";
  Bytes b(big_endian);
  b.put(7.0f);  // camera
  for (int i = 0; i < 6; ++i) {
    b.put(double(i % 3)).put(double(i / 3)).put(0.5 * i);
    b.put(0.25f);
    b.put(std::uint8_t(i % 3));
    for (int k = 0; k < i % 3; ++k) b.put(float(k));
    b.put(std::uint8_t(10 * i)).put(std::uint8_t(20 * i)).put(std::uint8_t(40 * i));
  }
  b.put(std::int32_t(4)).put(0u).put(1u).put(4u).put(3u).put(std::uint16_t(9));
  b.put(std::int32_t(4)).put(1u).put(2u).put(5u).put(4u).put(std::uint16_t(9));
  b.put(std::int32_t(0)).put(std::int32_t(1));
  return header + b.str();
}

void expect_quads(const io::MeshData& m) {
  ASSERT_EQ(m.vertices.sizes(), (at::IntArrayRef{6, 3}));
  for (int i = 0; i < 6; ++i) {
    EXPECT_FLOAT_EQ(m.vertices[i][0].item<float>(), float(i % 3));
    EXPECT_FLOAT_EQ(m.vertices[i][1].item<float>(), float(i / 3));
    EXPECT_FLOAT_EQ(m.vertices[i][2].item<float>(), 0.5f * i);
    EXPECT_NEAR(m.colors[i][2].item<float>(), 40.0 * i / 255.0, 1e-6);
  }
  EXPECT_FALSE(m.normals.defined());
  const at::Tensor want = at::tensor({0, 1, 4, 0, 4, 3, 1, 2, 5, 1, 5, 4}, at::kLong).view({4, 3});
  EXPECT_TRUE(at::equal(m.faces, want)) << m.faces;
}

int files_in(const fs::path& dir) {
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

// An axis-aligned box (8 vertices, 12 outward triangles) with one colour per corner.
io::GlbPart colored_box() {
  io::GlbPart p;
  p.name = "Box";
  p.material = "BoxMaterial";
  p.vertices = at::tensor({0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 1.f, 1.f, 0.f, 0.f, 1.f, 0.f,
                           0.f, 0.f, 2.f, 1.f, 0.f, 2.f, 1.f, 1.f, 2.f, 0.f, 1.f, 2.f})
                   .view({8, 3});
  p.faces = at::tensor({0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4,
                        2, 3, 7, 2, 7, 6, 1, 2, 6, 1, 6, 5, 0, 4, 7, 0, 7, 3},
                       at::kLong)
                .view({12, 3});
  p.colors = p.vertices / 2;
  p.base_color = {0.5f, 0.25f, 1.f, 1.f};
  return p;
}

// The 4x4 checker: white where row + column is even, red elsewhere. (H,W,3)
at::Tensor checker() {
  at::Tensor t = at::ones({4, 4, 3});
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      if ((r + c) % 2) t[r][c].copy_(at::tensor({1.f, 0.f, 0.f}));
    }
  }
  return t;
}

// A unit quad beside the box, textured with the checker; glTF UVs put (0,0) at the image's
// top-left, so the quad's top-left corner (0,1,0) gets (0,0).
io::GlbPart textured_quad() {
  io::GlbPart p;
  p.name = "Quad";
  p.material = "QuadMaterial";
  p.vertices =
      at::tensor({2.f, 0.f, 0.f, 3.f, 0.f, 0.f, 3.f, 1.f, 0.f, 2.f, 1.f, 0.f}).view({4, 3});
  p.faces = at::tensor({0, 1, 2, 0, 2, 3}, at::kLong).view({2, 3});
  p.uvs = at::tensor({0.f, 1.f, 1.f, 1.f, 1.f, 0.f, 0.f, 0.f}).view({4, 2});
  p.texture = checker();
  return p;
}

}  // namespace

// ---- PLY meshes ------------------------------------------------------------------------------

TEST(PlyMesh, RoundTripWithNormalsAndColors) {
  test::TempDir dir;
  const io::MeshData m = tetrahedron();
  io::write_ply_mesh(dir / "t.ply", m);
  const io::MeshData back = io::read_ply_mesh(dir / "t.ply");
  EXPECT_TRUE(at::equal(back.vertices, m.vertices));
  EXPECT_TRUE(at::equal(back.faces, m.faces));
  EXPECT_EQ(back.faces.scalar_type(), at::kLong);
  EXPECT_TRUE(at::equal(back.normals, m.normals));
  EXPECT_TRUE(at::allclose(back.colors, m.colors, 0, 1e-6));
  EXPECT_EQ(files_in(dir.path()), 1);
}

TEST(PlyMesh, RoundTripWithoutOptionalsAndWithoutFaces) {
  test::TempDir dir;
  io::MeshData m = tetrahedron();
  m.normals = at::Tensor();
  m.colors = at::Tensor();
  io::write_ply_mesh(dir / "plain.ply", m);
  const io::MeshData back = io::read_ply_mesh(dir / "plain.ply");
  EXPECT_TRUE(at::equal(back.vertices, m.vertices));
  EXPECT_TRUE(at::equal(back.faces, m.faces));
  EXPECT_FALSE(back.normals.defined());
  EXPECT_FALSE(back.colors.defined());
  m.faces = at::Tensor();
  io::write_ply_mesh(dir / "points.ply", m);
  EXPECT_EQ(io::read_ply_mesh(dir / "points.ply").faces.sizes(), (at::IntArrayRef{0, 3}));
}

TEST(PlyMesh, HeaderDescribesWhatWasWritten) {
  test::TempDir dir;
  io::write_ply_mesh(dir / "t.ply", tetrahedron());
  const io::PlyHeader h = io::read_ply_header(dir / "t.ply");
  EXPECT_EQ(h.format, io::PlyFormat::kBinaryLittleEndian);
  ASSERT_EQ(h.elements.size(), 2u);
  EXPECT_EQ(h.elements[0].name, "vertex");
  EXPECT_EQ(h.elements[0].count, 4);
  ASSERT_EQ(h.elements[0].properties.size(), 9u);
  EXPECT_EQ(h.elements[0].properties[6].name, "red");
  EXPECT_EQ(h.elements[0].properties[6].type, io::PlyType::kUInt8);
  EXPECT_EQ(h.elements[1].name, "face");
  EXPECT_TRUE(h.elements[1].properties[0].is_list);
  // Header + 4 vertices * (9 floats... 6 floats + 3 bytes) + 4 faces * (1 + 3 ints).
  EXPECT_EQ(fs::file_size(dir / "t.ply"), h.data_offset + 4 * 27 + 4 * 13);
}

TEST(PlyMesh, ReadsBinaryBothByteOrdersSkippingUnknownProperties) {
  test::TempDir dir;
  for (bool big : {false, true}) {
    const fs::path p = dir / (big ? "be.ply" : "le.ply");
    test::write_bytes(p, binary_quads(big));
    expect_quads(io::read_ply_mesh(p));
  }
}

TEST(PlyMesh, ReadsAsciiWithFloatColorsAndPolygons) {
  test::TempDir dir;
  const std::string text =
      "ply\r\nformat ascii 1.0\r\n"
      "comment made by hand\n"
      "element vertex 5\n"
      "property float x\nproperty float y\nproperty float z\n"
      "property float nx\nproperty float ny\nproperty float nz\n"
      "property list uchar int tags\n"
      "property float red\nproperty float green\nproperty float blue\n"
      "element face 2\n"
      "property uchar kind\nproperty list uchar int vertex_index\n"
      "end_header\n"
      "0 0 0  0 0 1  0      0.1 0.2 0.3\n"
      "1 0 0  0 0 1  2 5 6  0.4 0.5 0.6\n"
      "1 1 0  0 0 1  1 7    0.7 0.8 0.9\n"
      "0 1 0  0 0 1  0      1 1 1\n"
      "0.5 2 -1e-3  0 0 1  0  0 0 0\n"
      "1 5 0 1 2 4 3\n"
      "2 3 0 2 1\n";
  test::write_bytes(dir / "a.ply", text);
  const io::MeshData m = io::read_ply_mesh(dir / "a.ply");
  ASSERT_EQ(m.vertices.size(0), 5);
  EXPECT_FLOAT_EQ(m.vertices[4][2].item<float>(), -1e-3f);
  EXPECT_FLOAT_EQ(m.colors[1][1].item<float>(), 0.5f);
  EXPECT_FLOAT_EQ(m.normals[3][2].item<float>(), 1.0f);
  // The pentagon becomes a fan of 3 triangles, then the triangle.
  const at::Tensor want = at::tensor({0, 1, 2, 0, 2, 4, 0, 4, 3, 0, 2, 1}, at::kLong).view({4, 3});
  EXPECT_TRUE(at::equal(m.faces, want)) << m.faces;
}

TEST(PlyCorrupt, TruncatedBinaryNamed) {
  test::TempDir dir;
  const std::string full = binary_quads(false);
  for (std::size_t cut : {std::size_t(40), std::size_t(60)}) {
    test::write_bytes(dir / "cut.ply", full.substr(0, full.size() - cut));
    EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / "cut.ply"), "cut.ply");
    EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / "cut.ply"), "truncated");
  }
  io::write_ply_mesh(dir / "t.ply", tetrahedron());
  const std::string bytes = read_file(dir / "t.ply");
  test::write_bytes(dir / "t_cut.ply", bytes.substr(0, bytes.size() - 5));
  EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / "t_cut.ply"), "t_cut.ply");
  // A header promising far more rows than the file holds.
  std::string huge = bytes;
  huge.replace(huge.find("element vertex 4"), 16, "element vertex 999999999");
  test::write_bytes(dir / "huge.ply", huge);
  EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / "huge.ply"), "huge.ply");
}

TEST(PlyCorrupt, BadHeadersNamed) {
  test::TempDir dir;
  const auto expect_bad = [&](const std::string& name, const std::string& text,
                              const std::string& needle) {
    test::write_bytes(dir / name, text);
    EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / name), name);
    EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / name), needle);
  };
  expect_bad("notply.ply", "solid cube\nfacet normal 0 0 1\n", "not a PLY");
  expect_bad("noend.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n",
             "end_header");
  expect_bad("type.ply",
             "ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n",
             "float128");
  expect_bad("format.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n", "format");
  expect_bad("noxyz.ply",
             "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n", "'y'");
  expect_bad("empty.ply", "", "empty");
  // Found by fuzzing: a second 'vertex' element doubled the x column beside the others.
  expect_bad("twice.ply",
             "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nelement vertex 1\n"
             "property float x\nproperty float y\nproperty float z\nend_header\n0\n0 0 0\n",
             "element 'vertex' declared twice");
  expect_bad("xx.ply",
             "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float x\n"
             "property float y\nproperty float z\nend_header\n0 0 0 0\n",
             "property 'x' of element 'vertex' declared twice");
  // Found by fuzzing: a NUL byte hid the rest of an element line (its count parsed, its name
  // swallowed), and 2·10^13 rows of an element without properties were walked one by one.
  expect_bad("nul.ply",
             std::string("ply\nformat ascii 1.0\nelement face 22222222222222") + '\0' +
                 "ertex\nend_header\n",
             "contains a NUL byte");
  test::write_bytes(dir / "empty_rows.ply",
                    "ply\nformat binary_little_endian 1.0\nelement face 22222222222222\n"
                    "element vertex 0\nproperty float x\nend_header\n");
  const io::PlyContent rows = io::read_ply(dir / "empty_rows.ply", {{"face", {}}});  // at once
  EXPECT_EQ(rows.header.elements.front().count, 22222222222222);
}

TEST(PlyCorrupt, BadAsciiValuesAndIndicesNamed) {
  test::TempDir dir;
  const std::string head =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  test::write_bytes(dir / "token.ply", head + "0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n");
  EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / "token.ply"), "token.ply");
  EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / "token.ply"), "line 11");
  test::write_bytes(dir / "index.ply", head + "0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
  EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / "index.ply"), "index.ply");
  EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / "index.ply"), "vertex 3");
  test::write_bytes(dir / "short.ply", head + "0 0 0\n1 0 0\n0 1 0\n3 0 1\n");
  EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / "short.ply"), "short.ply");
  EXPECT_DAMA_ERROR(io::read_ply_mesh(dir / "missing.ply"), "missing.ply");
}

TEST(PlyMesh, WriterRejectsBadTensorsNamingFile) {
  test::TempDir dir;
  io::MeshData m = tetrahedron();
  m.faces = at::tensor({0, 1, 9}, at::kLong).view({1, 3});
  EXPECT_DAMA_ERROR(io::write_ply_mesh(dir / "idx.ply", m), "idx.ply");
  m = tetrahedron();
  m.colors = at::zeros({3, 3});
  EXPECT_DAMA_ERROR(io::write_ply_mesh(dir / "col.ply", m), "col.ply");
  EXPECT_EQ(files_in(dir.path()), 0);
}

// ---- OBJ -------------------------------------------------------------------------------------

TEST(Obj, RoundTripWithColorsAndNormals) {
  test::TempDir dir;
  io::MeshData m = tetrahedron();
  m.vertices = m.vertices + 1.0f / 3.0f;  // values that need all 9 significant digits
  io::write_obj(dir / "t.obj", m);
  const io::MeshData back = io::read_obj(dir / "t.obj");
  EXPECT_TRUE(at::equal(back.vertices, m.vertices));
  EXPECT_TRUE(at::equal(back.faces, m.faces));
  EXPECT_TRUE(at::equal(back.colors, m.colors));
  EXPECT_TRUE(at::equal(back.normals, m.normals));
  m.colors = at::Tensor();
  m.normals = at::Tensor();
  io::write_obj(dir / "plain.obj", m);
  const io::MeshData plain = io::read_obj(dir / "plain.obj");
  EXPECT_FALSE(plain.colors.defined());
  EXPECT_FALSE(plain.normals.defined());
  EXPECT_NE(read_file(dir / "plain.obj").find("\nf 1 3 2\n"), std::string::npos);
}

TEST(Obj, ReadsIndexFormsNegativeIndicesAndPolygons) {
  test::TempDir dir;
  test::write_bytes(dir / "q.obj",
                    "# comment\r\nmtllib x.mtl\no thing\ng part\n"
                    "v 0 0 0 255 0 0\nv 1 0 0 0 255 0\nv 1 1 0 0 0 255\nv 0 1 0 255 255 255\n"
                    "vt 0 0\nvt 1 0\nvn 0 0 1\n"
                    "usemtl m\ns off\n"
                    "f 1/1/1 2/2/1 3/1/1 4/2/1\n"
                    "f -4//1 -2//1 -1//1\n"
                    "f 1/1 2/2 3/1\n"
                    "l 1 2\n");
  const io::MeshData m = io::read_obj(dir / "q.obj");
  ASSERT_EQ(m.vertices.size(0), 4);
  const at::Tensor want = at::tensor({0, 1, 2, 0, 2, 3, 0, 2, 3, 0, 1, 2}, at::kLong).view({4, 3});
  EXPECT_TRUE(at::equal(m.faces, want)) << m.faces;
  ASSERT_TRUE(m.colors.defined());  // 0..255 colours are rescaled
  EXPECT_FLOAT_EQ(m.colors[1][1].item<float>(), 1.0f);
  EXPECT_FLOAT_EQ(m.colors[0][1].item<float>(), 0.0f);
  ASSERT_TRUE(m.normals.defined());
  EXPECT_FLOAT_EQ(m.normals[3][2].item<float>(), 1.0f);
}

TEST(ObjCorrupt, BadNumbersAndIndicesNamedWithLine) {
  test::TempDir dir;
  test::write_bytes(dir / "num.obj", "v 0 0 0\nv 1 x 0\n");
  EXPECT_DAMA_ERROR(io::read_obj(dir / "num.obj"), "num.obj");
  EXPECT_DAMA_ERROR(io::read_obj(dir / "num.obj"), "line 2");
  test::write_bytes(dir / "range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
  EXPECT_DAMA_ERROR(io::read_obj(dir / "range.obj"), "range.obj");
  test::write_bytes(dir / "neg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n");
  EXPECT_DAMA_ERROR(io::read_obj(dir / "neg.obj"), "neg.obj");
  test::write_bytes(dir / "zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
  EXPECT_DAMA_ERROR(io::read_obj(dir / "zero.obj"), "line 4");
  test::write_bytes(dir / "cut.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n");
  EXPECT_DAMA_ERROR(io::read_obj(dir / "cut.obj"), "cut.obj");
  EXPECT_DAMA_ERROR(io::read_obj(dir / "absent.obj"), "absent.obj");
}

// ---- splat PLY -------------------------------------------------------------------------------

namespace {

io::SplatCloud random_splats(int n, int scale_cols) {
  at::manual_seed(11);
  io::SplatCloud s;
  s.means = at::randn({n, 3});
  s.quats = at::randn({n, 4}) * 3;  // not normalised on purpose
  s.scales = at::rand({n, scale_cols}) * 0.05 + 1e-3;
  s.opacities = at::rand({n}) * 0.98 + 0.01;
  s.colors = at::rand({n, 3});
  return s;
}

}  // namespace

TEST(SplatPly, StandardLayoutAndStoredActivations) {
  test::TempDir dir;
  const io::SplatCloud s = random_splats(50, 3);
  io::write_splat_ply(dir / "s.ply", s);
  const io::PlyHeader h = io::read_ply_header(dir / "s.ply");
  ASSERT_EQ(h.elements.size(), 1u);
  std::vector<std::string> names;
  for (const auto& p : h.elements[0].properties) {
    EXPECT_EQ(p.type, io::PlyType::kFloat32) << p.name;
    names.push_back(p.name);
  }
  const std::vector<std::string> standard = {
      "x",       "y",       "z",       "nx",      "ny",    "nz",    "f_dc_0", "f_dc_1", "f_dc_2",
      "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2",  "rot_3"};
  EXPECT_EQ(names, standard);

  io::PlyRequest req;
  for (const auto& n : standard) req["vertex"].insert(n);
  const io::PlyContent raw = io::read_ply(dir / "s.ply", req);
  const auto& col = raw.elements.at("vertex").scalars;
  for (int i = 0; i < 50; i += 7) {
    const double o = s.opacities[i].item<double>();
    EXPECT_NEAR(col.at("opacity")[i], std::log(o / (1 - o)), 1e-4);
    EXPECT_NEAR(col.at("scale_1")[i], std::log(s.scales[i][1].item<double>()), 1e-5);
    EXPECT_NEAR(col.at("f_dc_2")[i], (s.colors[i][2].item<double>() - 0.5) / 0.28209479177387814,
                1e-5);
    const at::Tensor q = s.quats[i] / s.quats[i].norm();
    EXPECT_NEAR(col.at("rot_0")[i], q[0].item<double>(), 1e-6);  // w first
    // nx ny nz: the rotation's third axis.
    const double w = q[0].item<double>(), x = q[1].item<double>(), y = q[2].item<double>();
    EXPECT_NEAR(col.at("nz")[i], 1 - 2 * (x * x + y * y), 1e-5);
    EXPECT_NEAR(col.at("ny")[i], 2 * (y * q[3].item<double>() - w * x), 1e-5);
  }
}

TEST(SplatPly, RoundTripThreeScales) {
  test::TempDir dir;
  const io::SplatCloud s = random_splats(40, 3);
  io::write_splat_ply(dir / "s.ply", s);
  const io::SplatCloud back = io::read_splat_ply(dir / "s.ply");
  EXPECT_TRUE(at::allclose(back.means, s.means, 0, 1e-7));
  EXPECT_TRUE(at::allclose(back.scales, s.scales, 1e-5, 1e-8));
  EXPECT_TRUE(at::allclose(back.opacities, s.opacities, 1e-4, 1e-6));
  EXPECT_TRUE(at::allclose(back.colors, s.colors, 0, 1e-6));
  const at::Tensor qn = s.quats / s.quats.norm(2, {1}, true);
  EXPECT_TRUE(at::allclose(back.quats, qn, 0, 1e-6));
}

TEST(SplatPly, SurfelScalesGetThirdThicknessScale) {
  test::TempDir dir;
  const io::SplatCloud s = random_splats(30, 2);
  io::write_splat_ply(dir / "surfels.ply", s, 2e-4f);
  const io::SplatCloud back = io::read_splat_ply(dir / "surfels.ply");
  ASSERT_EQ(back.scales.sizes(), (at::IntArrayRef{30, 3}));
  EXPECT_TRUE(at::allclose(back.scales.slice(1, 0, 2), s.scales, 1e-5, 1e-8));
  EXPECT_TRUE(at::allclose(back.scales.select(1, 2), at::full({30}, 2e-4f), 1e-5, 0));
}

TEST(SplatPly, ErrorsNameFile) {
  test::TempDir dir;
  io::SplatCloud s = random_splats(5, 3);
  s.scales[2][1] = 0.0f;
  EXPECT_DAMA_ERROR(io::write_splat_ply(dir / "zero.ply", s), "zero.ply");
  s = random_splats(5, 3);
  s.colors = at::zeros({4, 3});
  EXPECT_DAMA_ERROR(io::write_splat_ply(dir / "rows.ply", s), "rows.ply");
  io::write_ply_mesh(dir / "mesh.ply", tetrahedron());
  EXPECT_DAMA_ERROR(io::read_splat_ply(dir / "mesh.ply"), "mesh.ply");
  EXPECT_DAMA_ERROR(io::read_splat_ply(dir / "mesh.ply"), "f_dc_0");
  io::write_splat_ply(dir / "ok.ply", random_splats(20, 3));
  const std::string bytes = read_file(dir / "ok.ply");
  test::write_bytes(dir / "cut.ply", bytes.substr(0, bytes.size() - 10));
  EXPECT_DAMA_ERROR(io::read_splat_ply(dir / "cut.ply"), "cut.ply");
}

// ---- multi-part GLB --------------------------------------------------------------------------

TEST(PartsGlb, RoundTripsThroughAssimp) {
  test::TempDir dir;
  const auto path = dir / "parts.glb";
  io::write_parts_glb(path, {colored_box(), textured_quad()});

  const io::ImportedScene imported = io::import_scene(path);
  ASSERT_EQ(imported.meshes.size(), 2u);
  EXPECT_EQ(imported.num_materials, 3);  // assimp's glTF importer appends a default material
  EXPECT_EQ(imported.meshes[0].name, "Box");
  EXPECT_EQ(imported.meshes[1].name, "Quad");
  EXPECT_EQ(imported.meshes[0].num_vertices, 8);
  EXPECT_EQ(imported.meshes[0].num_faces, 12);
  EXPECT_EQ(imported.meshes[1].num_vertices, 4);
  EXPECT_EQ(imported.meshes[1].num_faces, 2);
  EXPECT_TRUE(imported.meshes[0].has_colors);
  EXPECT_FALSE(imported.meshes[1].has_colors);
  EXPECT_TRUE(imported.meshes[0].has_normals && imported.meshes[1].has_normals);
  // The same triangles, corner by corner: an importer may renumber the vertices (assimp 6 numbers
  // a glTF mesh's vertices in the order its faces first use them).
  const auto corners = [](const at::Tensor& v, const at::Tensor& f) {
    return v.index_select(0, f.reshape({-1}));
  };
  const io::GlbPart box_part = colored_box(), quad_part = textured_quad();
  EXPECT_TRUE(at::equal(corners(imported.meshes[0].vertices, imported.meshes[0].faces),
                        corners(box_part.vertices, box_part.faces)));
  EXPECT_TRUE(at::equal(corners(imported.meshes[1].vertices, imported.meshes[1].faces),
                        corners(quad_part.vertices, quad_part.faces)));

  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(path.string(), aiProcess_Triangulate);
  ASSERT_NE(scene, nullptr) << importer.GetErrorString();
  ASSERT_EQ(scene->mNumMeshes, 2u);
  std::map<std::string, const aiMesh*> meshes;
  for (unsigned i = 0; i < scene->mNumMeshes; ++i)
    meshes[scene->mMeshes[i]->mName.C_Str()] = scene->mMeshes[i];
  ASSERT_TRUE(meshes.count("Box") && meshes.count("Quad"));
  for (const char* name : {"Box", "Quad"}) {
    const aiNode* node = scene->mRootNode->FindNode(name);
    ASSERT_NE(node, nullptr) << name;
    ASSERT_EQ(node->mNumMeshes, 1u) << name;
    EXPECT_STREQ(scene->mMeshes[node->mMeshes[0]]->mName.C_Str(), name);
  }
  const aiMaterial* box = scene->mMaterials[meshes["Box"]->mMaterialIndex];
  const aiMaterial* quad = scene->mMaterials[meshes["Quad"]->mMaterialIndex];
  EXPECT_STREQ(box->GetName().C_Str(), "BoxMaterial");
  EXPECT_STREQ(quad->GetName().C_Str(), "QuadMaterial");
  aiColor4D factor;
  ASSERT_EQ(box->Get(AI_MATKEY_BASE_COLOR, factor), AI_SUCCESS);
  EXPECT_FLOAT_EQ(factor.r, 0.5f);
  EXPECT_FLOAT_EQ(factor.g, 0.25f);
  EXPECT_EQ(box->GetTextureCount(aiTextureType_DIFFUSE), 0u);

  // The texture is embedded, and decodes to the checker.
  ASSERT_EQ(scene->mNumTextures, 1u);
  aiString texture_path;
  ASSERT_EQ(quad->GetTexture(aiTextureType_DIFFUSE, 0, &texture_path), AI_SUCCESS);
  const aiTexture* texture = scene->GetEmbeddedTexture(texture_path.C_Str());
  ASSERT_NE(texture, nullptr) << texture_path.C_Str();
  EXPECT_EQ(texture->mHeight, 0u);  // compressed: mWidth bytes of the file
  EXPECT_TRUE(texture->CheckFormat("png")) << texture->achFormatHint;
  write_file_atomic(dir / "texture.png",
                    std::string(reinterpret_cast<const char*>(texture->pcData), texture->mWidth));
  EXPECT_TRUE(io::read_image(dir / "texture.png").equal(checker()));

  // assimp's glTF importer flips V into its lower-left origin: it reads (u, 1 − v).
  const aiMesh* q = meshes["Quad"];
  ASSERT_TRUE(q->HasTextureCoords(0));
  EXPECT_EQ(q->mNumUVComponents[0], 2u);
  const at::Tensor uvs = textured_quad().uvs;
  for (unsigned i = 0; i < q->mNumVertices; ++i) {
    EXPECT_EQ(q->mTextureCoords[0][i].x, uvs[i][0].item<float>()) << i;
    EXPECT_EQ(q->mTextureCoords[0][i].y, 1 - uvs[i][1].item<float>()) << i;
  }
}

TEST(PartsGlb, LayoutFollowsTheSpec) {
  test::TempDir dir;
  io::write_parts_glb(dir / "parts.glb", {colored_box(), textured_quad()});
  const std::string bytes = read_file(dir / "parts.glb");
  auto u32 = [&](std::size_t at) {
    std::uint32_t v;
    std::memcpy(&v, bytes.data() + at, 4);
    return v;
  };
  ASSERT_GE(bytes.size(), 28u);
  EXPECT_EQ(bytes.substr(0, 4), "glTF");
  EXPECT_EQ(u32(8), bytes.size());
  const std::uint32_t json_length = u32(12);
  EXPECT_EQ(bytes.substr(16, 4), "JSON");
  const std::size_t bin_at = 20 + json_length;
  EXPECT_EQ(bytes.substr(bin_at + 4, 4), std::string("BIN\0", 4));
  EXPECT_EQ(bin_at + 8 + u32(bin_at), bytes.size());

  const Json j = Json::parse(bytes.substr(20, json_length));
  EXPECT_EQ(j["scenes"][0]["nodes"], Json::array({0, 1}));
  EXPECT_EQ(j["nodes"][1]["name"], "Quad");
  EXPECT_FALSE(j.contains("skins"));
  for (const auto& view : j["bufferViews"]) EXPECT_EQ(view["byteOffset"].get<int>() % 4, 0);
  const Json& box = j["meshes"][0]["primitives"][0];
  EXPECT_EQ(box["mode"], 4);
  EXPECT_TRUE(box["attributes"].contains("COLOR_0"));
  EXPECT_FALSE(box["attributes"].contains("TEXCOORD_0"));
  const Json& position = j["accessors"][box["attributes"]["POSITION"].get<int>()];
  EXPECT_EQ(position["min"], Json::array({0.0, 0.0, 0.0}));
  EXPECT_EQ(position["max"], Json::array({1.0, 1.0, 2.0}));
  EXPECT_EQ(j["accessors"][box["indices"].get<int>()]["componentType"], 5125);
  const Json& quad = j["meshes"][1]["primitives"][0];
  EXPECT_EQ(j["accessors"][quad["attributes"]["TEXCOORD_0"].get<int>()]["type"], "VEC2");

  // Area-weighted vertex normals: the quad faces +z.
  const Json& normal = j["accessors"][quad["attributes"]["NORMAL"].get<int>()];
  const std::size_t normal_at =
      bin_at + 8 +
      j["bufferViews"][normal["bufferView"].get<int>()]["byteOffset"].get<std::size_t>();
  for (int v = 0; v < 4; ++v) {
    float n[3];
    std::memcpy(n, bytes.data() + normal_at + 12 * v, 12);
    EXPECT_EQ(n[0], 0.f);
    EXPECT_EQ(n[1], 0.f);
    EXPECT_EQ(n[2], 1.f);
  }

  const Json& material = j["materials"][1];
  EXPECT_EQ(material["name"], "QuadMaterial");
  EXPECT_EQ(material["doubleSided"], true);
  EXPECT_EQ(material["pbrMetallicRoughness"]["metallicFactor"], 0.0);
  EXPECT_EQ(material["pbrMetallicRoughness"]["roughnessFactor"], 1.0);
  EXPECT_FALSE(j["materials"][0]["pbrMetallicRoughness"].contains("baseColorTexture"));
  const int texture = material["pbrMetallicRoughness"]["baseColorTexture"]["index"];
  const Json& image = j["images"][j["textures"][texture]["source"].get<int>()];
  EXPECT_EQ(image["mimeType"], "image/png");
  const Json& view = j["bufferViews"][image["bufferView"].get<int>()];
  EXPECT_FALSE(view.contains("target"));
  EXPECT_EQ(bytes.substr(bin_at + 8 + view["byteOffset"].get<std::size_t>(),
                         view["byteLength"].get<std::size_t>()),
            io::encode_png(checker()));
  EXPECT_EQ(j["samplers"][j["textures"][texture]["sampler"].get<int>()]["magFilter"], 9729);
}

TEST(PartsGlb, LengthsBeyondTheFileAreRefusedBeforeAssimpAllocatesThem) {
  test::TempDir dir;
  io::write_parts_glb(dir / "parts.glb", {colored_box(), textured_quad()});
  const std::string good = read_file(dir / "parts.glb");
  const auto with_u32 = [&](std::size_t at, std::uint32_t value) {
    std::string bytes = good;
    std::memcpy(&bytes[at], &value, 4);
    return bytes;
  };
  std::uint32_t json_length;
  std::memcpy(&json_length, good.data() + 12, 4);
  const std::size_t bin_at = 20 + json_length;
  const auto path = dir / "bad.glb";
  const auto read = [&](const std::string& bytes) {
    write_file_atomic(path, bytes);
    return io::import_scene(path);
  };
  const std::string size = std::to_string(good.size());
  EXPECT_DAMA_ERROR(read(with_u32(12, 998120596)), "bad.glb");
  EXPECT_DAMA_ERROR(read(with_u32(12, 998120596)), "JSON chunk ends at byte 998120616");
  EXPECT_DAMA_ERROR(read(with_u32(bin_at, good.size())), "BIN chunk ends at byte");
  EXPECT_DAMA_ERROR(
      read(with_u32(8, good.size() + 1)),
      "header declares " + std::to_string(good.size() + 1) + " bytes, the file has " + size);
  EXPECT_DAMA_ERROR(read(good.substr(0, good.size() - 1)), "header declares");
  // assimp reads the JSON chunk whatever length the header declares (a fuzzer's input declared
  // 0 bytes and a 16 MB chunk).
  const std::string empty_header = with_u32(8, 0);
  std::string huge_json = empty_header;
  std::memcpy(&huge_json[12], "\x00\x00\x00\x01", 4);
  EXPECT_DAMA_ERROR(read(huge_json),
                    "JSON chunk ends at byte 16777236, beyond the " + size + " bytes of the file");
  // … and no BIN chunk beyond the declared length.
  write_file_atomic(path, empty_header);
  EXPECT_NO_THROW(io::require_glb_lengths_fit(path));
  // The BIN chunk starts after the JSON's padding to 4 bytes, which its length need not count.
  std::string json = good.substr(20, json_length);
  json.erase(json.find_last_not_of(' ') + 1);
  if (json.size() % 4 == 0) json += ' ';
  const auto json_bytes = static_cast<std::uint32_t>(json.size());
  json.resize((json.size() + 3) / 4 * 4, ' ');
  std::string unpadded = good.substr(0, 8) + "........JSON" + json + good.substr(bin_at);
  const auto unpadded_bytes = static_cast<std::uint32_t>(unpadded.size());
  std::memcpy(&unpadded[8], &unpadded_bytes, 4);
  std::memcpy(&unpadded[12], &json_bytes, 4);
  EXPECT_EQ(read(unpadded).meshes.size(), 2u);
  std::memcpy(&unpadded[20 + json.size()], &unpadded_bytes, 4);
  EXPECT_DAMA_ERROR(read(unpadded), "BIN chunk ends at byte");
  // glTF 1.0: the content and then the body, from the content's end rounded up to 4 bytes.
  std::string version1 = good.substr(0, 20) + std::string(12, ' ');
  const std::uint32_t one = 1, content = 9, zero = 0;
  std::memcpy(&version1[4], &one, 4);
  std::memcpy(&version1[12], &content, 4);
  std::memcpy(&version1[16], &zero, 4);
  const std::uint32_t content_end = 29;
  std::memcpy(&version1[8], &content_end, 4);
  EXPECT_DAMA_ERROR(read(version1),
                    "content, padded to 4 bytes, ends at byte 32, beyond the 29 "
                    "bytes of the length its header declares");
  // Within the lengths, assimp decides; bytes after the declared length are not read.
  EXPECT_EQ(read(good + std::string(64, '\xff')).meshes.size(), 2u);
  EXPECT_EQ(read(good).meshes.size(), 2u);
}

TEST(AssimpProbe, GltfStripsOfTooFewVerticesAreRefusedBeforeAssimpCountsTheirFaces) {
  test::TempDir dir;
  const auto path = dir / "strip.gltf";
  const auto with_primitive = [&](const std::string& primitive) {
    write_file_atomic(path,
                      R"({"asset": {"version": "2.0"}, "accessors": [{"count": 2}, {"count": 5}],
                          "meshes": [{"primitives": [{"attributes": {"POSITION": 1}}, )" +
                          primitive + "]}]}");
  };
  with_primitive(R"({"attributes": {}, "mode": 3})");
  EXPECT_DAMA_ERROR(io::require_gltf_strips_have_vertices(path), "strip.gltf");
  EXPECT_DAMA_ERROR(io::import_scene(path),
                    "glTF mesh 0 primitive 1: a line strip of 0 vertices (fewer than 2)");
  with_primitive(R"({"attributes": {"POSITION": 1}, "indices": 0, "mode": 6})");
  EXPECT_DAMA_ERROR(io::require_gltf_strips_have_vertices(path),
                    "a triangle fan of 2 vertices (fewer than 3)");
  with_primitive(R"({"attributes": {"POSITION": 0}, "mode": 2})");
  EXPECT_NO_THROW(io::require_gltf_strips_have_vertices(path));
  with_primitive(R"({"attributes": {"POSITION": 1}, "mode": 5})");
  EXPECT_NO_THROW(io::require_gltf_strips_have_vertices(path));
  with_primitive(R"({"attributes": {}, "mode": 4})");  // no triangles, not malformed
  EXPECT_NO_THROW(io::require_gltf_strips_have_vertices(path));
  with_primitive(R"({"attributes": {}, "mode": 3}, {)");  // not JSON: assimp refuses it
  EXPECT_NO_THROW(io::require_gltf_strips_have_vertices(path));
  // Read as assimp's rapidjson reads it: any bytes in strings, nothing after a NUL byte.
  with_primitive("{\"name\": \"\xd5\xff\", \"mode\": 3}");
  EXPECT_DAMA_ERROR(io::require_gltf_strips_have_vertices(path), "a line strip of 0 vertices");
  with_primitive(std::string("{\"mode\": 3}]}]}\0\0garbage", 23) + "{");
  EXPECT_DAMA_ERROR(io::require_gltf_strips_have_vertices(path), "a line strip of 0 vertices");
  with_primitive(R"({"mode": 4, "mode": 3})");
  EXPECT_DAMA_ERROR(io::require_gltf_strips_have_vertices(path), "the key 'mode' twice");
  with_primitive(R"({"attributes": {"POSITION": 1}, "indices": "0", "mode": 6})");
  EXPECT_NO_THROW(io::require_gltf_strips_have_vertices(path));  // indices no number: positions
  with_primitive(R"({"attributes": {"POSITION": 1}, "indices": 7, "mode": 6})");
  EXPECT_NO_THROW(io::require_gltf_strips_have_vertices(path));  // no such accessor: positions
  // In binary glTF, the JSON chunk.
  const auto u32 = [](std::uint32_t v) {
    return std::string(reinterpret_cast<const char*>(&v), 4);
  };
  std::string json = R"({"asset": {"version": "2.0"}, "meshes": [{"primitives": [{"mode": 5}]}]})";
  json.resize((json.size() + 3) / 4 * 4, ' ');
  const auto n = static_cast<std::uint32_t>(json.size());
  write_file_atomic(dir / "strip.glb", "glTF" + u32(2) + u32(20 + n) + u32(n) + "JSON" + json);
  EXPECT_DAMA_ERROR(io::require_gltf_strips_have_vertices(dir / "strip.glb"),
                    "a triangle strip of 0 vertices");
  io::write_parts_glb(dir / "parts.glb", {colored_box(), textured_quad()});
  EXPECT_NO_THROW(io::require_gltf_strips_have_vertices(dir / "parts.glb"));
}

// A probe that reports a crash of its own real child, killed by `signal`.
template <int signal>
int probe_killed_by(const std::filesystem::path&, unsigned) {
  const pid_t child = fork();
  if (child == 0) {
    raise(signal);
    _exit(0);
  }
  int status = 0;
  waitpid(child, &status, 0);
  return status;
}

TEST(AssimpProbe, ACrashOfTheInstalledProbeIsARefusalAndNullRestoresTheFork) {
  test::TempDir dir;
  io::write_parts_glb(dir / "parts.glb", {colored_box(), textured_quad()});
  io::set_assimp_probe(probe_killed_by<SIGKILL>);
  EXPECT_DAMA_ERROR(io::import_scene(dir / "parts.glb"), "parts.glb");
  EXPECT_DAMA_ERROR(io::import_scene(dir / "parts.glb"),
                    "the mesh reader (assimp) crashed on this file (signal 9)");
  io::set_assimp_probe(nullptr);
  EXPECT_EQ(io::import_scene(dir / "parts.glb").meshes.size(), 2u);
  EXPECT_EQ(io::probe_assimp_in_a_fork(dir / "parts.glb", aiProcess_Triangulate), 0);
}

TEST(AssimpImporters, AFileIsReadOnlyByTheImportersOfItsExtension) {
  test::TempDir dir;
  io::write_ply_mesh(dir / "mesh.ply", tetrahedron());
  const std::string ply = read_file(dir / "mesh.ply");
  EXPECT_EQ(io::import_scene(dir / "mesh.ply").meshes.at(0).num_faces, 4);
  write_file_atomic(dir / "MESH.PLY", ply);
  EXPECT_EQ(io::import_scene(dir / "MESH.PLY").meshes.at(0).num_faces, 4);
  // Unrestricted, assimp falls back on every importer's signature and reads these as PLY.
  write_file_atomic(dir / "mesh.glb", ply);
  EXPECT_DAMA_ERROR(io::import_scene(dir / "mesh.glb"), "mesh.glb");
  EXPECT_DAMA_ERROR(io::import_scene(dir / "mesh.glb"), "assimp cannot read it");
  write_file_atomic(dir / "mesh.xyz", ply);
  EXPECT_DAMA_ERROR(io::import_scene(dir / "mesh.xyz"), "assimp reads no '.xyz' files");
  write_file_atomic(dir / "mesh", ply);
  EXPECT_DAMA_ERROR(io::import_scene(dir / "mesh"), "a mesh file needs an extension");

  Assimp::Importer importer;
  const std::size_t all = importer.GetImporterCount();
  const std::size_t kept = io::keep_importers_of(importer, "glb");
  EXPECT_GT(kept, 0u);
  EXPECT_LT(kept, all);
  for (std::size_t i = 0; i < kept; ++i)
    EXPECT_TRUE(io::lists_extension(importer.GetImporterInfo(i)->mFileExtensions, "glb"));
  EXPECT_EQ(io::assimp_extension("a.b/Scan.GLB"), "glb");
  EXPECT_EQ(io::assimp_extension("a.b/scan"), "");
}

TEST(PartsGlb, BadInputIsNamedAndWritesNothing) {
  test::TempDir dir;
  const auto path = dir / "bad.glb";
  io::GlbPart box = colored_box();
  box.faces[3][1] = 8;
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {textured_quad(), box}), "faces");
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {textured_quad(), box}), "part 1 (Box)");
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {textured_quad(), box}), "bad.glb");
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {}), "parts");
  box = colored_box();
  box.vertices[2][0] = std::nan("");
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {box}), "vertices");
  box = colored_box();
  box.colors = at::zeros({7, 3});
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {box}), "colors");
  box = colored_box();
  box.base_color[3] = 2;
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {box}), "base_color");
  io::GlbPart quad = textured_quad();
  quad.uvs = at::Tensor();
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {quad}), "needs uvs");
  quad = textured_quad();
  quad.uvs = at::zeros({4, 3});
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {quad}), "uvs");
  quad = textured_quad();
  quad.texture = at::ones({4, 4, 4});
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {quad}), "texture");
  quad = textured_quad();
  quad.faces = at::zeros({0, 3}, at::kLong);
  EXPECT_DAMA_ERROR(io::write_parts_glb(path, {quad}), "faces");
  EXPECT_FALSE(fs::exists(path));
  EXPECT_EQ(files_in(dir.path()), 0);
}
