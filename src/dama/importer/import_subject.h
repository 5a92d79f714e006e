#pragma once
// `dama import`: a part-labelled clothed mesh → a dataset directory like `dama synth` writes
// (DESIGN.md §4), with a body fitted to the mesh:
//   scene.json, images/<view>.png (RGBA on white), masks/<view>.png, body.npz (the fit),
//   fit.json (the fit's figures), fit.png (the fitted body over the subject, front and side),
//   import.json (source, units and axes, the part table, the applied transform),
//   gt/<label>.ply, gt/samples_<label>.ply and gt/visible_<label>.ply (the samples a view
//   sees) per label (skin: only the faces a view sees),
//   gt/full.ply and gt/samples_full.ply (samples seen by a view), gt/face_labels.npy (the
//   outermost label above each face of the body template, cast along the fitted body's normals).
// The same rig and renderer as `dama synth` (lighting fixed in world space, RGB supersampled).
#include <cstdint>
#include <filesystem>
#include <string>

#include "dama/importer/body_fit.h"
#include "dama/importer/part_labels.h"
#include "dama/importer/placement.h"
#include "dama/synth/rig.h"

namespace dama::importer {

struct ImportOptions {
  std::filesystem::path mesh;
  LabelOptions labels;
  PlacementOptions placement;
  std::string body_model = "builtin";  // builtin | smplx
  std::filesystem::path model_path;    // SMPL-X file or folder
  std::string gender = "neutral";
  std::filesystem::path body_params;  // a given fit to start from (empty: fit from scratch)
  BodyFitOptions fit;
  int resolution = 512;
  int supersample = 3;
  synth::RigOptions rig;       // width/height from `resolution`
  int64_t samples = 100000;    // points per gt/samples_*.ply
  int64_t body_faces = 30000;  // built-in body template of gt/face_labels.npy
  bool overwrite = false;
};

struct ImportReport {
  Labelling labels;
  Placement placement;
  BodyFitReport fit;
  int64_t faces = 0, vertices = 0, parts = 0;
  std::vector<std::string> warnings;
  double seconds_read = 0, seconds_fit = 0, seconds_render = 0, seconds_write = 0;
};

// Written under a temporary name beside out_dir and renamed into place when complete; an
// existing non-empty out_dir is refused unless options.overwrite.
ImportReport import_subject(const ImportOptions& options, const std::filesystem::path& out_dir);

}  // namespace dama::importer
