// dama.Camera, dama.rasterize, dama.read_dataset, dama.Body, dama.synth, dama.import_subject and
// the image helpers.
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <chrono>
#include <map>
#include "bindings.h"
#include "convert.h"

#include "dama/body/load.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/importer/import_subject.h"
#include "dama/io/dataset.h"
#include "dama/io/image.h"
#include "dama/render/rasterize.h"
#include "dama/synth/subject.h"
#include "dama/synth/synthesize.h"

namespace dama::python {

namespace {

using namespace pybind11::literals;

at::Tensor matrix(const double* values, int64_t rows, int64_t cols) {
  return at::from_blob(const_cast<double*>(values), {rows, cols}, at::kDouble).clone();
}

void bind_camera(py::module_& m) {
  py::class_<geometry::Camera>(m, "Camera",
                               "A pinhole camera, OpenCV convention (x right, y down, z forward)")
      .def(py::init([](py::object K, py::object world_to_camera, int width, int height,
                       const std::string& name) {
             return make_camera(K, world_to_camera, width, height, name);
           }),
           "K"_a, "world_to_camera"_a, "width"_a, "height"_a, "name"_a = "")
      .def_property_readonly("K",
                             [](const geometry::Camera& c) { return matrix(c.K.data(), 3, 3); })
      .def_property_readonly(
          "world_to_camera",
          [](const geometry::Camera& c) { return matrix(c.world_to_camera.data(), 4, 4); })
      .def_readonly("width", &geometry::Camera::width)
      .def_readonly("height", &geometry::Camera::height)
      .def_readonly("name", &geometry::Camera::name)
      .def_property_readonly("centre",
                             [](const geometry::Camera& c) {
                               const geometry::Vec3 p = c.centre();
                               return at::tensor({p.x, p.y, p.z}, at::kDouble);
                             })
      .def("__repr__", [](const geometry::Camera& c) {
        return "dama.Camera(name='" + c.name + "', width=" + std::to_string(c.width) +
               ", height=" + std::to_string(c.height) + ")";
      });
  m.def(
      "look_at",
      [](std::array<double, 3> eye, std::array<double, 3> target, std::array<double, 3> up,
         double fov_x_deg, int width, int height, const std::string& name) {
        return geometry::look_at({eye[0], eye[1], eye[2]}, {target[0], target[1], target[2]},
                                 {up[0], up[1], up[2]}, fov_x_deg, width, height, name);
      },
      "A camera at `eye` looking at `target` (y up by default)", "eye"_a, "target"_a,
      "up"_a = std::array<double, 3>{0, 1, 0}, "fov_x_deg"_a = 48.5, "width"_a = 512,
      "height"_a = 512, "name"_a = "");
}

void bind_rasterize(py::module_& m) {
  m.def(
      "rasterize",
      [](const at::Tensor& means, const at::Tensor& quats, const at::Tensor& scales,
         const at::Tensor& opacities, const at::Tensor& features, const geometry::Camera& camera,
         std::optional<at::Tensor> background, bool antialiased, double antialias_variance,
         float near_plane, float far_plane, int tile_size) {
        render::Splats splats{means, quats, scales, opacities, features};
        render::RasterSettings settings;
        if (background) settings.background = *background;
        settings.antialiased = antialiased;
        settings.antialias_variance = antialias_variance;
        settings.near_plane = near_plane;
        settings.far_plane = far_plane;
        settings.tile_size = tile_size;
        render::RenderResult r;
        {
          py::gil_scoped_release release;
          r = render::rasterize(splats, camera, settings);
        }
        return py::dict("features"_a = r.features, "alpha"_a = r.alpha, "depth"_a = r.depth,
                        "median_depth"_a = r.median_depth, "normals"_a = r.normals);
      },
      "Differentiable 2DGS surfel rasterizer (docs/rasterizer.md). means (N,3), quats (N,4) "
      "w,x,y,z, scales (N,2), opacities (N), features (N,C), background (C) or None; one dtype "
      "(float32 or float64), CPU. Returns features (H,W,C), alpha, depth, median_depth (H,W,1) "
      "and normals (H,W,3).",
      "means"_a, "quats"_a, "scales"_a, "opacities"_a, "features"_a, "camera"_a,
      "background"_a = py::none(), "antialiased"_a = true,
      "antialias_variance"_a = render::kAntialiasVariance, "near_plane"_a = 0.01f,
      "far_plane"_a = 1e4f, "tile_size"_a = 16);
}

// For bench/bench_python_rasterize.py: seconds per forward call timed in C++ (no Python in the
// loop), to compare with the same call made from Python.
void bind_rasterize_timer(py::module_& m) {
  m.def(
      "_time_rasterize",
      [](const at::Tensor& means, const at::Tensor& quats, const at::Tensor& scales,
         const at::Tensor& opacities, const at::Tensor& features, const geometry::Camera& camera,
         int repeats) {
        const render::Splats splats{means, quats, scales, opacities, features};
        py::gil_scoped_release release;
        const auto start = std::chrono::steady_clock::now();
        for (int i = 0; i < repeats; ++i) render::rasterize(splats, camera);
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() /
               repeats;
      },
      "means"_a, "quats"_a, "scales"_a, "opacities"_a, "features"_a, "camera"_a, "repeats"_a = 10);
}

void bind_logging(py::module_& m) {
  m.def(
      "set_log_level",
      [](const std::string& level) {
        static const std::map<std::string, LogLevel> levels = {{"quiet", LogLevel::kQuiet},
                                                               {"warn", LogLevel::kWarn},
                                                               {"info", LogLevel::kInfo},
                                                               {"verbose", LogLevel::kVerbose}};
        const auto it = levels.find(level);
        require(it != levels.end(), "set_log_level",
                "unknown level '" + level + "' (quiet, warn, info, verbose)");
        set_log_level(it->second);
      },
      "Progress and log lines on stderr: quiet, warn, info (the default) or verbose", "level"_a);
}

void bind_dataset(py::module_& m) {
  py::class_<io::DatasetView>(m, "DatasetView")
      .def_readonly("camera", &io::DatasetView::camera)
      .def_readonly("image", &io::DatasetView::image)
      .def_readonly("mask", &io::DatasetView::mask)
      .def_readonly("split", &io::DatasetView::split)
      .def_property_readonly("name", [](const io::DatasetView& v) { return v.camera.name; });
  py::class_<io::Dataset>(m, "Dataset", "A dataset directory (docs/data_format.md)")
      .def_property_readonly("root", [](const io::Dataset& d) { return d.root; })
      .def_readonly("labels", &io::Dataset::labels)
      .def_readonly("views", &io::Dataset::views)
      .def_property_readonly("cameras",
                             [](const io::Dataset& d) {
                               std::vector<geometry::Camera> cams;
                               for (const auto& v : d.views) cams.push_back(v.camera);
                               return cams;
                             })
      .def_property_readonly("body_model", [](const io::Dataset& d) { return d.body.model; })
      .def("__len__", [](const io::Dataset& d) { return d.views.size(); })
      .def("split_indices", &io::Dataset::split_indices, "split"_a)
      .def(
          "image",
          [](const io::Dataset& d, int view, bool with_alpha) -> py::object {
            at::Tensor alpha;
            const at::Tensor rgb = d.load_image(view, with_alpha ? &alpha : nullptr);
            if (!with_alpha) return py::cast(rgb);
            return py::make_tuple(rgb, alpha.defined() ? py::cast(alpha) : py::none());
          },
          "(H,W,3) float32 in [0,1], composited on white; with alpha=True also the (H,W) "
          "coverage (None without an alpha channel)",
          "view"_a, "alpha"_a = false)
      .def("mask", &io::Dataset::load_mask, "(H,W) uint8 label ids", "view"_a)
      .def("body_params",
           [](const io::Dataset& d) {
             return to_dict(body::read_body_params(d.body_params_path()));
           })
      .def("__repr__", [](const io::Dataset& d) {
        return "dama.Dataset('" + d.root.string() + "', " + std::to_string(d.views.size()) +
               " views)";
      });
  m.def("read_dataset", &io::read_dataset, "Reads and checks a dataset directory", "path"_a);
}

body::BodyModel make_body(const std::string& model, const std::string& model_path, int64_t faces,
                          const std::string& gender, int subdivide) {
  body::BodySpec spec;
  spec.model = model;
  spec.model_path = model_path;
  spec.builtin.target_faces = faces;
  spec.smplx.gender = gender;
  spec.subdivide = subdivide;
  return body::load_body_model(spec);
}

py::dict posed_dict(const body::PosedBody& p, const at::Tensor& faces) {
  return py::dict("vertices"_a = p.vertices, "normals"_a = p.normals, "joints"_a = p.joints,
                  "faces"_a = faces);
}

void bind_body(py::module_& m) {
  py::class_<body::BodyModel>(m, "Body", "A body model posed by linear blend skinning")
      .def(py::init([](const std::string& model, const std::string& model_path, int64_t faces,
                       const std::string& gender, int subdivide) {
             py::gil_scoped_release release;
             return make_body(model, model_path, faces, gender, subdivide);
           }),
           "model"_a = "builtin", "model_path"_a = "", "faces"_a = 30000, "gender"_a = "neutral",
           "subdivide"_a = 0)
      .def_property_readonly("name", &body::BodyModel::name)
      .def_property_readonly("num_vertices", &body::BodyModel::num_vertices)
      .def_property_readonly("num_faces", &body::BodyModel::num_faces)
      .def_property_readonly("num_betas", &body::BodyModel::num_betas)
      .def_property_readonly("joint_names", &body::BodyModel::joint_names)
      .def_property_readonly("parents", &body::BodyModel::parents)
      .def_property_readonly("template_vertices", &body::BodyModel::template_vertices)
      .def_property_readonly("faces", &body::BodyModel::faces)
      .def(
          "pose",
          [](const body::BodyModel& b, std::optional<py::dict> params) {
            const body::BodyParams p =
                params ? from_dict(*params, body::BodyParams(), "params") : body::BodyParams();
            body::PosedBody posed;
            {
              py::gil_scoped_release release;
              posed = b.pose(p);
            }
            return posed_dict(posed, b.faces());
          },
          "Poses the body: params is a dict with SMPL-X names (missing keys: zeros); returns "
          "vertices (V,3), normals (V,3), joints (J,3) and faces (F,3); differentiable in the "
          "parameter tensors",
          "params"_a = py::none());
  m.def(
      "read_body_params",
      [](const std::filesystem::path& path) { return to_dict(body::read_body_params(path)); },
      "body.npz or .json → dict of tensors", "path"_a);
  m.def(
      "write_body_params",
      [](const std::filesystem::path& path, const py::dict& params) {
        body::write_body_params(path, from_dict(params, body::BodyParams(), "params"));
      },
      "dict of tensors → body.npz or .json", "path"_a, "params"_a);
}

void bind_synth(py::module_& m) {
  m.def(
      "synth",
      [](int subject, const std::filesystem::path& out, int res, std::uint64_t seed,
         int train_views, int test_views, double fit_noise_deg, double fit_noise_shape,
         double fit_noise_transl, std::int64_t samples, std::int64_t body_faces, bool export_glb,
         bool overwrite) {
        synth::SynthOptions o;
        o.overwrite = overwrite;
        o.samples = samples;
        o.body_faces = body_faces;
        o.export_glb = export_glb;
        o.subject = subject;
        o.resolution = res;
        o.seed = seed;
        o.rig.train_views = train_views;
        o.rig.test_views = test_views;
        o.fit_noise.rotation_deg = fit_noise_deg;
        o.fit_noise.shape = fit_noise_shape;
        o.fit_noise.translation = fit_noise_transl;
        synth::SynthReport r;
        {
          py::gil_scoped_release release;
          r = synth::synthesize(o, out);
        }
        return py::dict("subject"_a = r.subject, "radius"_a = r.radius,
                        "body_faces"_a = r.body_faces, "garment_faces"_a = r.garment_faces);
      },
      "Writes synthetic subject `subject` (0..9) as a dataset with ground truth (dama synth)",
      "subject"_a, "out"_a, "res"_a = 512, "seed"_a = 0, "train_views"_a = 20, "test_views"_a = 12,
      "fit_noise_deg"_a = 3.0, "fit_noise_shape"_a = 0.015, "fit_noise_transl"_a = 0.005,
      "samples"_a = 100000, "body_faces"_a = 30000, "export_glb"_a = false, "overwrite"_a = false);
  m.attr("NUM_SUBJECTS") = synth::kNumSubjects;
}

void bind_import(py::module_& m) {
  m.def(
      "import_subject",
      [](const std::filesystem::path& mesh, const std::filesystem::path& out,
         const std::string& parts, const std::vector<std::string>& ignore, const std::string& body,
         const std::string& model_path, const std::string& gender, const std::string& body_params,
         int fit_iterations, const std::string& up, double scale, int res, int train_views,
         int test_views, int supersample, std::int64_t samples, std::int64_t body_faces,
         std::uint64_t seed, bool overwrite) {
        importer::ImportOptions o;
        o.mesh = mesh;
        o.labels.map = parts;
        o.labels.ignore = ignore;
        o.body_model = body;
        o.model_path = model_path;
        o.gender = gender;
        o.body_params = body_params;
        o.fit.iterations = fit_iterations;
        o.fit.seed = seed;
        o.placement.up = up;
        o.placement.scale = scale;
        o.resolution = res;
        o.rig.train_views = train_views;
        o.rig.test_views = test_views;
        o.supersample = supersample;
        o.samples = samples;
        o.body_faces = body_faces;
        o.overwrite = overwrite;
        importer::ImportReport r;
        {
          py::gil_scoped_release release;
          r = importer::import_subject(o, out);
        }
        return py::dict("parts"_a = r.parts, "faces"_a = r.faces, "vertices"_a = r.vertices,
                        "part_table"_a = r.labels.table(), "scale"_a = r.placement.scale,
                        "scale_reason"_a = r.placement.scale_reason,
                        "height_m"_a = r.placement.height_m, "fit_start"_a = r.fit.start,
                        "fit_skin_mean_mm"_a = r.fit.skin_mean_mm,
                        "fit_skin_p95_mm"_a = r.fit.skin_p95_mm,
                        "body_outside_clothing_percent"_a = r.fit.outside_percent,
                        "body_outside_skin_percent"_a = r.fit.outside_skin_percent,
                        "fit_verdict"_a = r.fit.verdict, "fit_poor"_a = r.fit.poor,
                        "body_params"_a = to_dict(r.fit.params), "warnings"_a = r.warnings);
      },
      "Turns a part-labelled clothed mesh into a dataset with a fitted body (dama import)",
      "mesh"_a, "out"_a, "parts"_a = "", "ignore"_a = std::vector<std::string>{},
      "body"_a = "builtin", "model_path"_a = "", "gender"_a = "neutral", "body_params"_a = "",
      "fit_iterations"_a = 300, "up"_a = "y", "scale"_a = 0.0, "res"_a = 512, "train_views"_a = 20,
      "test_views"_a = 12, "supersample"_a = 3, "samples"_a = 100000, "body_faces"_a = 30000,
      "seed"_a = 0, "overwrite"_a = false);
}

void bind_images(py::module_& m) {
  m.def("read_image", &io::read_image, "PNG or JPEG → (H,W,C) float32 in [0,1]", "path"_a);
  m.def("write_png", &io::write_png, "(H,W,C) float32 in [0,1] (or uint8) → PNG", "path"_a,
        "image"_a);
}

}  // namespace

void bind_core(py::module_& m) {
  bind_camera(m);
  bind_rasterize(m);
  bind_rasterize_timer(m);
  bind_logging(m);
  bind_dataset(m);
  bind_body(m);
  bind_synth(m);
  bind_import(m);
  bind_images(m);
}

}  // namespace dama::python
