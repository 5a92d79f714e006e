#include "dama/io/splat_ply.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/io/ply.h"
#include "dama/io/tensor_checks.h"

namespace fs = std::filesystem;

namespace dama::io {
namespace {

const char* const kFloatProperties[] = {
    "x",       "y",       "z",       "nx",      "ny",    "nz",    "f_dc_0", "f_dc_1", "f_dc_2",
    "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2",  "rot_3"};

at::Tensor contiguous_float(const at::Tensor& t) {
  return t.to(at::kCPU, at::kFloat).contiguous();
}

}  // namespace

std::string splat_ply_bytes(const SplatCloud& splats, float thickness, const std::string& source) {
  detail::require_matrix(splats.means, -1, 3, "means", source);
  const std::int64_t n = splats.means.size(0);
  detail::require_matrix(splats.quats, n, 4, "quats", source);
  require(splats.scales.defined() && splats.scales.dim() == 2 && splats.scales.size(0) == n &&
              (splats.scales.size(1) == 2 || splats.scales.size(1) == 3),
          source, "scales must be (N,2) or (N,3) with N = " + std::to_string(n));
  require(splats.opacities.defined() && splats.opacities.numel() == n, source,
          "opacities must have N = " + std::to_string(n) + " values");
  detail::require_matrix(splats.colors, n, 3, "colors", source);
  require(thickness > 0 && std::isfinite(thickness), source, "thickness must be positive");

  const at::Tensor means = contiguous_float(splats.means);
  const at::Tensor quats = contiguous_float(splats.quats);
  const at::Tensor scales = contiguous_float(splats.scales);
  const at::Tensor opac = contiguous_float(splats.opacities.reshape({n}));
  const at::Tensor colors = contiguous_float(splats.colors);
  const int scale_cols = static_cast<int>(scales.size(1));
  const float* mp = means.data_ptr<float>();
  const float* qp = quats.data_ptr<float>();
  const float* sp = scales.data_ptr<float>();
  const float* op = opac.data_ptr<float>();
  const float* cp = colors.data_ptr<float>();

  PlyWriter ply;
  ply.comment("3D Gaussian Splatting layout, written by dama");
  ply.begin_element("vertex", n);
  for (const char* p : kFloatProperties) ply.add_property(p, PlyType::kFloat32);
  std::string& body = ply.body();
  body.reserve(n * 17 * 4);
  for (std::int64_t i = 0; i < n; ++i) {
    const float* q = qp + 4 * i;
    const double qn = std::sqrt(double(q[0]) * q[0] + double(q[1]) * q[1] + double(q[2]) * q[2] +
                                double(q[3]) * q[3]);
    if (!(qn > 0 && std::isfinite(qn))) {
      throw Error(source, "splat " + std::to_string(i) + " has a zero or non-finite quaternion");
    }
    const double w = q[0] / qn, x = q[1] / qn, y = q[2] / qn, z = q[3] / qn;
    for (int k = 0; k < 3; ++k) append_binary(body, mp[3 * i + k]);
    // Third column of the rotation matrix: the surfel normal.
    append_binary(body, static_cast<float>(2 * (x * z + w * y)));
    append_binary(body, static_cast<float>(2 * (y * z - w * x)));
    append_binary(body, static_cast<float>(1 - 2 * (x * x + y * y)));
    for (int k = 0; k < 3; ++k) {
      append_binary(body, static_cast<float>((cp[3 * i + k] - 0.5) / kShC0));
    }
    const double o = std::clamp(static_cast<double>(op[i]), 1e-6, 1.0 - 1e-6);
    append_binary(body, static_cast<float>(std::log(o / (1.0 - o))));
    for (int k = 0; k < 3; ++k) {
      const float s = k < scale_cols ? sp[scale_cols * i + k] : thickness;
      if (!(s > 0 && std::isfinite(s))) {
        throw Error(source, "splat " + std::to_string(i) +
                                " has a non-positive or non-finite scale " + std::to_string(s));
      }
      append_binary(body, static_cast<float>(std::log(static_cast<double>(s))));
    }
    for (double c : {w, x, y, z}) append_binary(body, static_cast<float>(c));
  }
  return ply.header() + body;
}

void write_splat_ply(const fs::path& path, const SplatCloud& splats, float thickness) {
  write_file_atomic(path, splat_ply_bytes(splats, thickness, path.string()));
}

SplatCloud read_splat_ply(const fs::path& path) {
  const std::string source = path.string();
  PlyRequest request;
  for (const char* p : kFloatProperties) request["vertex"].insert(p);
  const PlyContent content = read_ply(path, request);
  require(content.header.find("vertex") != nullptr, source, "no 'vertex' element");
  const PlyElementData& vd = content.elements.at("vertex");
  const auto column = [&](const std::string& name) -> const std::vector<float>& {
    const auto it = vd.scalars.find(name);
    require(it != vd.scalars.end(), source,
            "element 'vertex' lacks property '" + name + "' of the splat layout");
    return it->second;
  };
  const std::int64_t n = vd.count;
  const bool three_scales = vd.scalars.count("scale_2") > 0;
  const int scale_cols = three_scales ? 3 : 2;

  // Every column is found, and holds the declared rows, before anything is allocated: a header
  // may declare more rows than any file holds.
  const std::vector<float>* pos[3] = {&column("x"), &column("y"), &column("z")};
  const std::vector<float>* dc[3] = {&column("f_dc_0"), &column("f_dc_1"), &column("f_dc_2")};
  const std::vector<float>* rot[4] = {&column("rot_0"), &column("rot_1"), &column("rot_2"),
                                      &column("rot_3")};
  std::vector<const std::vector<float>*> scl = {&column("scale_0"), &column("scale_1")};
  if (three_scales) scl.push_back(&column("scale_2"));
  const std::vector<float>& opacity = column("opacity");
  for (const auto& [name, values] : vd.scalars) {
    require(static_cast<std::int64_t>(values.size()) == n, source,
            "element 'vertex' declares " + std::to_string(n) + " rows but property '" + name +
                "' holds " + std::to_string(values.size()));
  }

  SplatCloud s;
  const auto opts = at::TensorOptions().dtype(at::kFloat);
  s.means = at::empty({n, 3}, opts);
  s.quats = at::empty({n, 4}, opts);
  s.scales = at::empty({n, scale_cols}, opts);
  s.opacities = at::empty({n}, opts);
  s.colors = at::empty({n, 3}, opts);

  float* mp = s.means.data_ptr<float>();
  float* qp = s.quats.data_ptr<float>();
  float* sp = s.scales.data_ptr<float>();
  float* op = s.opacities.data_ptr<float>();
  float* cp = s.colors.data_ptr<float>();
  for (std::int64_t i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) {
      mp[3 * i + k] = (*pos[k])[i];
      cp[3 * i + k] = static_cast<float>(0.5 + kShC0 * (*dc[k])[i]);
    }
    double qn = 0;
    for (int k = 0; k < 4; ++k) qn += double((*rot[k])[i]) * (*rot[k])[i];
    qn = std::sqrt(qn);
    for (int k = 0; k < 4; ++k)
      qp[4 * i + k] = qn > 0 ? static_cast<float>((*rot[k])[i] / qn) : 0.f;
    if (qn == 0) qp[4 * i] = 1.f;
    for (int k = 0; k < scale_cols; ++k) {
      sp[scale_cols * i + k] = static_cast<float>(std::exp(double((*scl[k])[i])));
    }
    op[i] = static_cast<float>(1.0 / (1.0 + std::exp(-double(opacity[i]))));
  }
  return s;
}

}  // namespace dama::io
