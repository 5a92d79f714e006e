#pragma once
// Units and axes of an imported subject: the dataset is in metres, y up, standing on the floor
// y = 0, centred above the origin.
#include <ATen/core/Tensor.h>

#include <string>

#include "dama/importer/subject_mesh.h"

namespace dama::importer {

struct PlacementOptions {
  std::string up = "y";  // the file's up axis: x, y, z, -x, -y or -z (turned to +y)
  double scale = 0;      // metres per file unit; 0: from the subject's height (m, cm or mm)
};

struct Placement {
  double scale = 1;          // metres per file unit
  std::string scale_reason;  // "given (--scale)", "height 172.3 file units: centimetres", ...
  std::string up = "y";
  at::Tensor translation;  // (3) float64 metres, added after rotating and scaling
  double height_m = 0;     // floor to the top of the subject
};

// Moves every part of `subject` into the dataset's frame (vertices and normals). Throws
// dama::Error naming the file when the units cannot be told or an option is bad.
Placement place_subject(SubjectMesh& subject, const PlacementOptions& options);

}  // namespace dama::importer
