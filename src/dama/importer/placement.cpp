#include "dama/importer/placement.h"

#include <ATen/ATen.h>

#include <cmath>
#include <map>
#include <sstream>
#include <vector>

#include "dama/core/error.h"

namespace dama::importer {
namespace {

// A person is 0.5–2.5 m tall; the first unit that makes the height one is the file's.
bool units_from_height(double height, double* scale, std::string* reason) {
  struct Unit {
    double metres;
    const char* name;
  };
  for (const Unit u : {Unit{1.0, "metres"}, Unit{0.01, "centimetres"}, Unit{0.001, "millimetres"},
                       Unit{0.0254, "inches"}}) {
    const double h = height * u.metres;
    if (h >= 0.5 && h <= 2.5) {
      std::ostringstream s;
      s << "height " << height << " file units: " << u.name;
      *scale = u.metres;
      *reason = s.str();
      return true;
    }
  }
  return false;
}

// The proper rotation that takes the file's up axis to +y (rows: the new x, y, z in old ones).
at::Tensor rotation_to_y_up(const std::string& up) {
  static const std::map<std::string, std::vector<double>> rotations = {
      {"x", {0, -1, 0, 1, 0, 0, 0, 0, 1}}, {"-x", {0, 1, 0, -1, 0, 0, 0, 0, 1}},
      {"y", {1, 0, 0, 0, 1, 0, 0, 0, 1}},  {"-y", {1, 0, 0, 0, -1, 0, 0, 0, -1}},
      {"z", {1, 0, 0, 0, 0, 1, 0, -1, 0}}, {"-z", {1, 0, 0, 0, 0, -1, 0, 1, 0}}};
  const auto it = rotations.find(!up.empty() && up[0] == '+' ? up.substr(1) : up);
  require(it != rotations.end(), "--up", "must be one of x, y, z, -x, -y, -z, got '" + up + "'");
  return at::tensor(it->second, at::kDouble).view({3, 3}).to(at::kFloat);
}

}  // namespace

Placement place_subject(SubjectMesh& subject, const PlacementOptions& o) {
  const std::string source = subject.source.string();
  const at::Tensor rotation = rotation_to_y_up(o.up);  // (3,3) float32
  require(std::isfinite(o.scale) && o.scale >= 0, "--scale", "must be a positive number");
  Placement p;
  p.up = o.up;
  auto turn = [&](at::Tensor& t) {  // (N,3) float32
    if (t.defined()) t = t.matmul(rotation.t()).contiguous();
  };
  at::Tensor lo, hi;
  for (Part& part : subject.parts) {
    turn(part.vertices);
    turn(part.normals);
    const at::Tensor a = std::get<0>(part.vertices.min(0)), b = std::get<0>(part.vertices.max(0));
    lo = lo.defined() ? at::minimum(lo, a) : a;
    hi = hi.defined() ? at::maximum(hi, b) : b;
  }
  const at::Tensor lo64 = lo.to(at::kDouble), hi64 = hi.to(at::kDouble);
  const double height = (hi64[1] - lo64[1]).item<double>();
  if (o.scale > 0) {
    p.scale = o.scale;
    p.scale_reason = "given (--scale)";
  } else {
    require(units_from_height(height, &p.scale, &p.scale_reason), source,
            "cannot tell the units: the subject is " + std::to_string(height) +
                " file units tall along " + o.up +
                " (neither metres, centimetres, millimetres nor inches make it a person of "
                "0.5-2.5 m); give --scale (metres per unit) or check --up");
  }
  p.height_m = height * p.scale;
  require(p.height_m > 0.05 && p.height_m < 10, source,
          "the subject would be " + std::to_string(p.height_m) + " m tall; check --scale and --up");
  const at::Tensor centre = (lo64 + hi64) * 0.5 * p.scale;
  p.translation = at::stack({-centre[0], -lo64[1] * p.scale, -centre[2]});
  const at::Tensor t = p.translation.to(at::kFloat);
  for (Part& part : subject.parts) {
    part.vertices = (part.vertices * static_cast<float>(p.scale) + t).contiguous();
  }
  return p;
}

}  // namespace dama::importer
