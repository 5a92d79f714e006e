#pragma once
// `dama synth`: one subject → a dataset directory (DESIGN.md §4) with ground truth:
//   scene.json, images/<view>.png (RGBA: RGB composited on white, alpha = coverage),
//   masks/<view>.png (label ids at pixel centres), body.npz (fitted = truth + noise),
//   synth.json (the subject description, rig and layering check),
//   gt/body.npz (true parameters), gt/body.ply (true posed body), gt/<label>.ply per garment
//   layer, gt/skin.ply (body faces no garment covers), gt/full.ply (skin + garments),
//   gt/samples_<label>.ply and gt/samples_skin.ply (area-uniform samples of each surface),
//   gt/visible_<label>.ply (those of them seen by at least one camera: what a scan of the
//   dressed subject holds of that layer), gt/samples_full.ply (samples of full.ply seen by at
//   least one camera); with export_glb also subject.glb (the rendered meshes as binary glTF:
//   "Body" with material "Skin", then one vertex-coloured mesh per garment named by its kind,
//   e.g. "TShirt" with "TShirtMaterial"; metres, y up).
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "dama/io/dataset.h"
#include "dama/synth/garments.h"
#include "dama/synth/rig.h"
#include "dama/synth/scene.h"
#include "dama/synth/synth_body.h"

namespace dama::synth {

struct SynthOptions {
  int subject = 0;
  std::uint64_t seed = 0;
  int resolution = 512;
  int supersample = 3;  // RGB anti-aliasing: supersample² samples per pixel
  RigOptions rig;       // width/height are taken from `resolution`
  FitNoise fit_noise;
  int64_t samples = 100000;    // points per samples_*.ply (before the visibility filter of full)
  int64_t body_faces = 30000;  // built-in body template size
  DressOptions dress;
  bool overwrite = false;   // replace an existing, non-empty output folder
  bool export_glb = false;  // also write subject.glb
};

struct SynthReport {
  std::string subject;  // one-line description
  double radius = 0;    // camera distance used (m)
  int64_t body_faces = 0, garment_faces = 0;
  int repairs = 0;
  std::string layering;  // the passing check's summary
  double seconds_body = 0, seconds_dress = 0, seconds_render = 0, seconds_write = 0;
};

// Renders every view of `rig`, writes images/<view>.png (RGBA) and masks/<view>.png under
// dataset.root and appends the views to dataset.views; returns the views' depth and face ids
// (their RGBA dropped) and cameras, in rig order.
struct RenderedViews {
  std::vector<ViewImages> images;
  std::vector<geometry::Camera> cameras;
};
RenderedViews write_views(const AvatarMesh& mesh, const Rig& rig, int supersample,
                          io::Dataset& dataset);

// Written under a temporary name beside out_dir and renamed into place when complete; an
// existing non-empty out_dir is refused unless options.overwrite.
SynthReport synthesize(const SynthOptions& options, const std::filesystem::path& out_dir);

}  // namespace dama::synth
