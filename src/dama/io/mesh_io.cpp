#include "dama/io/mesh_io.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string_view>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/io/ply.h"
#include "dama/io/tensor_checks.h"

namespace fs = std::filesystem;

namespace dama::io {
namespace {

at::Tensor float_matrix(const std::vector<float>& flat, std::int64_t rows, std::int64_t cols) {
  at::Tensor t = at::empty({rows, cols}, at::TensorOptions().dtype(at::kFloat));
  std::copy(flat.begin(), flat.end(), t.data_ptr<float>());
  return t;
}

at::Tensor long_matrix(const std::vector<std::int64_t>& flat, std::int64_t cols) {
  const auto rows = static_cast<std::int64_t>(flat.size()) / cols;
  at::Tensor t = at::empty({rows, cols}, at::TensorOptions().dtype(at::kLong));
  std::copy(flat.begin(), flat.end(), t.data_ptr<std::int64_t>());
  return t;
}

// Interleaves three equally long columns into a (N,3) float32 tensor.
at::Tensor stack_columns(const std::vector<float>& a, const std::vector<float>& b,
                         const std::vector<float>& c, float scale) {
  const auto n = static_cast<std::int64_t>(a.size());
  at::Tensor t = at::empty({n, 3}, at::TensorOptions().dtype(at::kFloat));
  float* p = t.data_ptr<float>();
  for (std::int64_t i = 0; i < n; ++i) {
    p[3 * i] = a[i] * scale;
    p[3 * i + 1] = b[i] * scale;
    p[3 * i + 2] = c[i] * scale;
  }
  return t;
}

// Checked, CPU, contiguous copies of a mesh's tensors for the writers.
struct MeshArrays {
  at::Tensor vertices, faces, normals, colors;  // float32, int64, float32, float32
};

MeshArrays checked_mesh(const MeshData& mesh, const std::string& source) {
  detail::require_matrix(mesh.vertices, -1, 3, "vertices", source);
  const std::int64_t v = mesh.vertices.size(0);
  MeshArrays out;
  out.vertices = mesh.vertices.to(at::kCPU, at::kFloat).contiguous();
  if (mesh.faces.defined()) {
    detail::require_matrix(mesh.faces, -1, 3, "faces", source);
    require(!at::isFloatingType(mesh.faces.scalar_type()), source, "faces must be integer");
    out.faces = mesh.faces.to(at::kCPU, at::kLong).contiguous();
    if (out.faces.numel() > 0) {
      require(out.faces.min().item<std::int64_t>() >= 0 && out.faces.max().item<std::int64_t>() < v,
              source, "faces reference vertices outside 0.." + std::to_string(v - 1));
    }
  } else {
    out.faces = at::empty({0, 3}, at::TensorOptions().dtype(at::kLong));
  }
  if (mesh.normals.defined()) {
    detail::require_matrix(mesh.normals, v, 3, "normals", source);
    out.normals = mesh.normals.to(at::kCPU, at::kFloat).contiguous();
  }
  if (mesh.colors.defined()) {
    detail::require_matrix(mesh.colors, v, 3, "colors", source);
    out.colors = mesh.colors.to(at::kCPU, at::kFloat).contiguous();
  }
  return out;
}

// Appends the triangles of polygon (first..first+n) as a fan.
void fan_triangulate(const std::int64_t* corners, std::int64_t n, std::vector<std::int64_t>& out) {
  for (std::int64_t k = 1; k + 1 < n; ++k) {
    out.push_back(corners[0]);
    out.push_back(corners[k]);
    out.push_back(corners[k + 1]);
  }
}

std::uint8_t to_byte(float c) {
  const float v = std::isfinite(c) ? std::min(1.0f, std::max(0.0f, c)) : 0.0f;
  return static_cast<std::uint8_t>(std::lround(v * 255.0f));
}

// ---- OBJ parsing ----------------------------------------------------------------------------

class ObjParser {
 public:
  ObjParser(const std::string& text, std::string source)
      : text_(text), source_(std::move(source)) {}

  MeshData parse() {
    std::size_t pos = 0;
    while (pos < text_.size()) {
      std::size_t end = text_.find('\n', pos);
      if (end == std::string::npos) end = text_.size();
      ++line_;
      parse_line(std::string_view(text_).substr(pos, end - pos));
      pos = end + 1;
    }
    return finish();
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw Error(source_, "line " + std::to_string(line_) + ": " + what);
  }

  static std::vector<std::string_view> words(std::string_view line) {
    std::vector<std::string_view> out;
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
      std::size_t j = i;
      while (j < line.size() && !std::isspace(static_cast<unsigned char>(line[j]))) ++j;
      if (j > i) out.push_back(line.substr(i, j - i));
      i = j;
    }
    return out;
  }

  double number(std::string_view word) const {
    const std::string s(word);
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(s.c_str(), &end);
    if (end != s.c_str() + s.size() || errno == ERANGE || !std::isfinite(v)) {
      fail("'" + s + "' is not a number");
    }
    return v;
  }

  // OBJ index (1-based, or negative = relative to the `count` defined so far) → 0-based.
  std::int64_t index(std::string_view word, std::int64_t count, const char* what) const {
    const std::string s(word);
    char* end = nullptr;
    const long long v = std::strtoll(s.c_str(), &end, 10);
    if (s.empty() || end != s.c_str() + s.size() || v == 0) {
      fail("bad " + std::string(what) + " index '" + s + "'");
    }
    if (v < 0) {
      if (-v > count) fail(std::string(what) + " index " + s + " points before the first one");
      return count + v;
    }
    return v - 1;
  }

  void parse_line(std::string_view line) {
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const auto w = words(line);
    if (w.empty() || w[0][0] == '#') return;
    if (w[0] == "v") {
      if (w.size() < 4) fail("vertex needs x y z");
      for (int k = 1; k <= 3; ++k) positions_.push_back(static_cast<float>(number(w[k])));
      if (w.size() >= 7) {
        for (int k = 4; k <= 6; ++k) colors_.push_back(static_cast<float>(number(w[k])));
      } else {
        all_colored_ = false;
      }
    } else if (w[0] == "vn") {
      if (w.size() < 4) fail("normal needs x y z");
      for (int k = 1; k <= 3; ++k) vn_.push_back(static_cast<float>(number(w[k])));
    } else if (w[0] == "f") {
      if (w.size() < 4) fail("face needs at least 3 vertices");
      const auto vcount = static_cast<std::int64_t>(positions_.size() / 3);
      const auto ncount = static_cast<std::int64_t>(vn_.size() / 3);
      std::vector<std::int64_t> corners;
      for (std::size_t k = 1; k < w.size(); ++k) {
        const std::string_view corner = w[k];
        const std::size_t s1 = corner.find('/');
        const std::int64_t v = index(corner.substr(0, s1), vcount, "vertex");
        corners.push_back(v);
        if (s1 == std::string_view::npos) continue;
        const std::size_t s2 = corner.find('/', s1 + 1);
        if (s2 == std::string_view::npos) continue;
        const std::int64_t n = index(corner.substr(s2 + 1), ncount, "normal");
        if (n >= ncount) fail("normal index out of range");
        corner_normals_.emplace_back(v, n);
      }
      fan_triangulate(corners.data(), static_cast<std::int64_t>(corners.size()), faces_);
    }
  }

  MeshData finish() {
    const auto v = static_cast<std::int64_t>(positions_.size() / 3);
    for (std::size_t i = 0; i < faces_.size(); ++i) {
      if (faces_[i] >= v) {
        throw Error(source_, "face refers to vertex " + std::to_string(faces_[i] + 1) +
                                 ", but the file has " + std::to_string(v) + " vertices");
      }
    }
    MeshData mesh;
    mesh.vertices = float_matrix(positions_, v, 3);
    mesh.faces = faces_.empty() ? at::empty({0, 3}, at::TensorOptions().dtype(at::kLong))
                                : long_matrix(faces_, 3);
    if (all_colored_ && v > 0) {
      float peak = 0;
      for (float c : colors_) peak = std::max(peak, c);
      mesh.colors = float_matrix(colors_, v, 3);
      if (peak > 1.0f) mesh.colors = mesh.colors / 255.0f;
    }
    if (!corner_normals_.empty() && v > 0) {
      std::vector<std::int64_t> normal_of(v, -1);
      for (const auto& [vi, ni] : corner_normals_) {
        if (vi < v) normal_of[vi] = ni;
      }
      if (std::find(normal_of.begin(), normal_of.end(), -1) == normal_of.end()) {
        std::vector<float> normals(3 * v);
        for (std::int64_t i = 0; i < v; ++i) {
          for (int k = 0; k < 3; ++k) normals[3 * i + k] = vn_[3 * normal_of[i] + k];
        }
        mesh.normals = float_matrix(normals, v, 3);
      }
    }
    return mesh;
  }

  const std::string& text_;
  std::string source_;
  int line_ = 0;
  std::vector<float> positions_, colors_, vn_;
  bool all_colored_ = true;
  std::vector<std::int64_t> faces_;
  std::vector<std::pair<std::int64_t, std::int64_t>> corner_normals_;
};

void append_number(std::string& out, float v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, " %.9g", static_cast<double>(v));
  out += buf;
}

}  // namespace

MeshData read_ply_mesh(const fs::path& path) {
  const std::string source = path.string();
  const PlyRequest request = {
      {"vertex", {"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"}},
      {"face", {"vertex_indices", "vertex_index"}},
  };
  const PlyContent content = read_ply(path, request);
  const PlyElement* vertex_el = content.header.find("vertex");
  require(vertex_el != nullptr, source, "no 'vertex' element");
  const PlyElementData& vd = content.elements.at("vertex");
  for (const char* p : {"x", "y", "z"}) {
    require(vd.scalars.count(p) > 0, source,
            std::string("element 'vertex' lacks property '") + p + "'");
  }
  MeshData mesh;
  mesh.vertices = stack_columns(vd.scalars.at("x"), vd.scalars.at("y"), vd.scalars.at("z"), 1.0f);
  const std::int64_t v = vd.count;
  const at::Tensor bad = at::isfinite(mesh.vertices).all(1).logical_not().nonzero();
  require(bad.size(0) == 0, source,
          bad.size(0) ? "vertex " + std::to_string(bad[0][0].item<std::int64_t>()) +
                            " has a non-finite coordinate"
                      : "");
  if (vd.scalars.count("nx") && vd.scalars.count("ny") && vd.scalars.count("nz")) {
    mesh.normals =
        stack_columns(vd.scalars.at("nx"), vd.scalars.at("ny"), vd.scalars.at("nz"), 1.0f);
  }
  if (vd.scalars.count("red") && vd.scalars.count("green") && vd.scalars.count("blue")) {
    const PlyType t = vertex_el->find("red")->type;
    const bool integer = t != PlyType::kFloat32 && t != PlyType::kFloat64;
    mesh.colors = stack_columns(vd.scalars.at("red"), vd.scalars.at("green"), vd.scalars.at("blue"),
                                integer ? 1.0f / 255.0f : 1.0f);
  }

  std::vector<std::int64_t> tris;
  const auto face_it = content.elements.find("face");
  if (face_it != content.elements.end()) {
    const auto& lists = face_it->second.lists;
    auto list_it = lists.find("vertex_indices");
    if (list_it == lists.end()) list_it = lists.find("vertex_index");
    require(list_it != lists.end() || face_it->second.count == 0, source,
            "element 'face' lacks a 'vertex_indices' list");
    if (list_it != lists.end()) {
      const PlyList& list = list_it->second;
      tris.reserve(3 * face_it->second.count);
      for (std::size_t r = 0; r + 1 < list.offsets.size(); ++r) {
        const std::int64_t first = list.offsets[r];
        const std::int64_t n = list.offsets[r + 1] - first;
        if (n < 3) {
          throw Error(source, "face " + std::to_string(r) + " has " + std::to_string(n) +
                                  " vertices (at least 3 needed)");
        }
        for (std::int64_t k = 0; k < n; ++k) {
          const std::int64_t idx = list.values[first + k];
          if (idx < 0 || idx >= v) {
            throw Error(source, "face " + std::to_string(r) + " refers to vertex " +
                                    std::to_string(idx) + ", but the file has " +
                                    std::to_string(v) + " vertices");
          }
        }
        fan_triangulate(list.values.data() + first, n, tris);
      }
    }
  }
  mesh.faces =
      tris.empty() ? at::empty({0, 3}, at::TensorOptions().dtype(at::kLong)) : long_matrix(tris, 3);
  return mesh;
}

void write_ply_mesh(const fs::path& path, const MeshData& mesh) {
  const std::string source = path.string();
  const MeshArrays m = checked_mesh(mesh, source);
  const std::int64_t v = m.vertices.size(0);
  const std::int64_t f = m.faces.size(0);
  require(v <= std::numeric_limits<std::int32_t>::max(), source,
          "too many vertices for int indices");

  PlyWriter ply;
  ply.comment("written by dama");
  ply.begin_element("vertex", v);
  for (const char* p : {"x", "y", "z"}) ply.add_property(p, PlyType::kFloat32);
  if (m.normals.defined()) {
    for (const char* p : {"nx", "ny", "nz"}) ply.add_property(p, PlyType::kFloat32);
  }
  if (m.colors.defined()) {
    for (const char* p : {"red", "green", "blue"}) ply.add_property(p, PlyType::kUInt8);
  }
  ply.begin_element("face", f);
  ply.add_list_property("vertex_indices", PlyType::kUInt8, PlyType::kInt32);

  std::string& body = ply.body();
  body.reserve(v * 27 + f * 13);
  const float* pos = m.vertices.data_ptr<float>();
  const float* nrm = m.normals.defined() ? m.normals.data_ptr<float>() : nullptr;
  const float* col = m.colors.defined() ? m.colors.data_ptr<float>() : nullptr;
  for (std::int64_t i = 0; i < v; ++i) {
    for (int k = 0; k < 3; ++k) append_binary(body, pos[3 * i + k]);
    if (nrm) {
      for (int k = 0; k < 3; ++k) append_binary(body, nrm[3 * i + k]);
    }
    if (col) {
      for (int k = 0; k < 3; ++k) append_binary(body, to_byte(col[3 * i + k]));
    }
  }
  const std::int64_t* idx = m.faces.data_ptr<std::int64_t>();
  for (std::int64_t i = 0; i < f; ++i) {
    append_binary(body, std::uint8_t{3});
    for (int k = 0; k < 3; ++k) append_binary(body, static_cast<std::int32_t>(idx[3 * i + k]));
  }
  ply.write(path);
}

MeshData read_obj(const fs::path& path) {
  const std::string text = read_file(path);
  return ObjParser(text, path.string()).parse();
}

void write_obj(const fs::path& path, const MeshData& mesh) {
  const std::string source = path.string();
  const MeshArrays m = checked_mesh(mesh, source);
  const std::int64_t v = m.vertices.size(0);
  const std::int64_t f = m.faces.size(0);
  std::string out = "# written by dama\n";
  out.reserve(out.size() + v * 64 + f * 32);
  const float* pos = m.vertices.data_ptr<float>();
  const float* col = m.colors.defined() ? m.colors.data_ptr<float>() : nullptr;
  const float* nrm = m.normals.defined() ? m.normals.data_ptr<float>() : nullptr;
  for (std::int64_t i = 0; i < v; ++i) {
    out += 'v';
    for (int k = 0; k < 3; ++k) append_number(out, pos[3 * i + k]);
    if (col) {
      for (int k = 0; k < 3; ++k) append_number(out, col[3 * i + k]);
    }
    out += '\n';
  }
  if (nrm) {
    for (std::int64_t i = 0; i < v; ++i) {
      out += "vn";
      for (int k = 0; k < 3; ++k) append_number(out, nrm[3 * i + k]);
      out += '\n';
    }
  }
  const std::int64_t* idx = m.faces.data_ptr<std::int64_t>();
  char buf[160];
  for (std::int64_t i = 0; i < f; ++i) {
    const long long a = idx[3 * i] + 1, b = idx[3 * i + 1] + 1, c = idx[3 * i + 2] + 1;
    if (nrm) {
      std::snprintf(buf, sizeof buf, "f %lld//%lld %lld//%lld %lld//%lld\n", a, a, b, b, c, c);
    } else {
      std::snprintf(buf, sizeof buf, "f %lld %lld %lld\n", a, b, c);
    }
    out += buf;
  }
  write_file_atomic(path, out);
}

}  // namespace dama::io
