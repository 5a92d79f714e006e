// dama.reconstruct, dama.evaluate and dama.Avatar: the avatar operations the CLI runs
// (render, pose, check, transfer, reorder, remove, mesh, save).
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <memory>

#include "bindings.h"
#include "convert.h"
#include "dama/avatar/avatar_render.h"
#include "dama/avatar/garment_mesh.h"
#include "dama/avatar/layered_avatar.h"
#include "dama/compose/layers.h"
#include "dama/compose/transfer.h"
#include "dama/core/labels.h"
#include "dama/eval/evaluate.h"
#include "dama/eval/layer_checks.h"
#include "dama/recon/reconstruct.h"
#include "dama/render/rasterize.h"

namespace dama::python {

namespace {

using namespace pybind11::literals;
namespace fs = std::filesystem;

py::dict reconstruct(const fs::path& data, const fs::path& out, const std::string& preset,
                     std::optional<py::dict> config, bool resume,
                     std::optional<py::function> progress, const std::string& body_model_path,
                     const std::string& device) {
  recon::ReconstructOptions o;
  o.data = data;
  o.out = out;
  o.config = recon::preset_config(preset);
  if (config) o.config = recon::config_from_json(to_json(*config), o.config, "config");
  o.body_model_path = body_model_path;
  o.resume = resume;
  o.device = device;
  PythonProgress observe(progress);
  recon::ReconstructSummary s;
  {
    py::gil_scoped_release release;
    s = recon::reconstruct(o);
  }
  return py::dict("stage_seconds"_a = s.stage_seconds, "gaussians"_a = s.gaussians,
                  "stage1_train_view_miou"_a = s.stage1_train_view_miou,
                  "stage2_relabelled_faces"_a = s.stage2_relabelled_faces,
                  "body_outside_given_px"_a = s.body_outside_given_px,
                  "body_outside_refined_px"_a = s.body_outside_refined_px,
                  "body_objective_given"_a = s.body_objective_given,
                  "body_objective_refined"_a = s.body_objective_refined,
                  "body_fit_kept_given"_a = s.body_fit_kept_given);
}

// An avatar with its body rig (built once, shared by the avatars posed from it).
struct Avatar {
  avatar::LayeredAvatar avatar;
  std::shared_ptr<const model::BodyRig> rig;
  std::string source;  // where it was loaded from, for errors

  model::PosedRig posed() const { return model::pose_rig(*rig, avatar.body.params); }
};

Avatar load(const fs::path& path, const std::string& body_model_path) {
  Avatar a;
  a.source = path.string();
  py::gil_scoped_release release;
  a.avatar = avatar::load_avatar(path);
  avatar::BodyReference body = a.avatar.body;
  if (!body_model_path.empty()) body.model_path = body_model_path;
  a.rig = std::make_shared<const model::BodyRig>(avatar::make_rig(body, a.source + "/avatar.json"));
  avatar::check_anchors(a.avatar, *a.rig, a.source);
  return a;
}

std::vector<int> layer_indices(const Avatar& a,
                               const std::optional<std::vector<std::string>>& names) {
  std::vector<int> indices;
  if (!names) return indices;
  for (const auto& name : *names) {
    const int i = a.avatar.find(name);
    require(i >= 0, "layers", "no layer '" + name + "' in " + a.source);
    indices.push_back(i);
  }
  return indices;
}

py::dict layer_dict(const avatar::Layer& layer) {
  const model::AnchoredGaussians& g = layer.gaussians;
  py::dict d("name"_a = layer.name, "label"_a = label_name(layer.label),
             "mean_param"_a = model::to_string(g.mean_param), "face_id"_a = g.face_id,
             "bary_logits"_a = g.bary_logits, "offset_raw"_a = g.offset_raw,
             "offset_base"_a = g.offset_base, "rot_rel"_a = g.rot_rel, "log_scale"_a = g.log_scale,
             "opacity_logit"_a = g.opacity_logit, "color"_a = g.features);
  if (g.local_xyz.defined()) d["local_xyz"] = g.local_xyz;
  return d;
}

py::object check_json(const Avatar& a) {
  eval::PoseCheck check;
  {
    py::gil_scoped_release release;
    check = eval::check_pose(a.avatar, *a.rig, a.posed());
  }
  return to_python(eval::to_json(check));
}

// Restacks (and refines the named layers) after an edit, as `dama layers` does.
py::object restack(Avatar& a, const std::vector<std::string>& refine, double gap, int iterations,
                   const std::string& device = "auto") {
  compose::RefineOptions options;
  options.iterations = iterations;
  options.device = device;
  PythonProgress observe;
  compose::ComposeReport r;
  {
    py::gil_scoped_release release;
    r = compose::restack_and_refine(a.avatar, *a.rig, refine, options, gap);
  }
  return to_python(compose::to_json(r));
}

py::dict mesh_dict(const avatar::GarmentMesh& m) {
  return py::dict("name"_a = m.name, "label"_a = label_name(m.label), "vertices"_a = m.vertices,
                  "faces"_a = m.faces, "normals"_a = m.normals, "colors"_a = m.colors,
                  "ok"_a = m.ok(), "body_min_distance_mm"_a = 1000 * m.body.min_distance,
                  "body_crossings"_a = m.body.crossings, "self_crossings"_a = m.self_crossings);
}

void bind_avatar_class(py::module_& m) {
  py::class_<Avatar>(m, "Avatar", "A layered avatar (an avatar directory) and its body rig")
      .def_static("load", &load, "Reads an avatar directory", "path"_a, "body_model"_a = "")
      .def_property_readonly("layers",
                             [](const Avatar& a) {
                               std::vector<std::string> names;
                               for (const auto& l : a.avatar.layers) names.push_back(l.name);
                               return names;
                             })
      .def_property_readonly("num_gaussians",
                             [](const Avatar& a) { return a.avatar.num_gaussians(); })
      .def_property_readonly("body_params",
                             [](const Avatar& a) { return to_dict(a.avatar.body.params); })
      .def(
          "layer",
          [](const Avatar& a, const std::string& name) {
            const int i = a.avatar.find(name);
            require(i >= 0, "layer", "no layer '" + name + "' in " + a.source);
            return layer_dict(a.avatar.layers[i]);
          },
          "The layer's anchored parameters as tensors (shared with the avatar)", "name"_a)
      .def(
          "splats",
          [](const Avatar& a, std::optional<std::vector<std::string>> layers) {
            const auto indices = layer_indices(a, layers);
            avatar::AvatarSplats s;
            {
              py::gil_scoped_release release;
              s = avatar::avatar_splats(a.avatar, a.posed().surface, indices);
            }
            return py::dict("means"_a = s.geometry.means, "quats"_a = s.geometry.quats,
                            "scales"_a = s.geometry.scales, "opacities"_a = s.geometry.opacities,
                            "colors"_a = s.colors, "layer_of"_a = s.layer_of);
          },
          "World-space splats in the avatar's pose, for dama.rasterize", "layers"_a = py::none())
      .def(
          "render",
          [](const Avatar& a, const geometry::Camera& camera,
             std::optional<std::vector<std::string>> layers, std::array<float, 3> background,
             const std::string& device) {
            const auto indices = layer_indices(a, layers);
            const at::Device where = render::select_device(device, "device");
            avatar::AvatarRender r;
            {
              py::gil_scoped_release release;
              r = avatar::render_avatar(a.avatar, a.posed().surface, camera, indices, background,
                                        where);
            }
            return py::dict("rgb"_a = r.rgb, "alpha"_a = r.alpha, "labels"_a = r.labels);
          },
          "rgb (H,W,3), alpha (H,W,1) and labels (H,W) of the avatar (or of some layers), "
          "rasterized on `device` (cpu, cuda, cuda:N or auto), returned on the CPU",
          "camera"_a, "layers"_a = py::none(), "background"_a = std::array<float, 3>{1.f, 1.f, 1.f},
          "device"_a = "auto")
      .def(
          "pose",
          [](const Avatar& a, const py::dict& params) {
            Avatar posed = a;
            for (auto& layer : posed.avatar.layers) {
              layer.gaussians = compose::copy_gaussians(layer.gaussians);
            }
            posed.avatar.body.params = from_dict(params, a.avatar.body.params, "params");
            return posed;
          },
          "A copy of the avatar (its own tensors) on the body posed by `params` (dict with SMPL-X "
          "names; the keys "
          "not given keep the avatar's values)",
          "params"_a)
      .def("check", &check_json,
           "Body penetration (paper and exact readings) and layer order in the avatar's pose")
      .def(
          "transfer",
          [](const Avatar& a, const std::string& layer, Avatar& to, const std::string& name,
             const std::vector<std::string>& replace, const std::vector<std::string>& order,
             bool refine, double gap, int iterations, const std::string& device) {
            compose::TransferOptions o;
            o.layer = layer;
            o.name = name;
            o.replace = replace;
            o.order = order;
            o.refine = refine;
            o.gap = gap;
            o.refine_options.iterations = iterations;
            o.refine_options.device = device;
            PythonProgress observe;
            compose::TransferResult r;
            {
              py::gil_scoped_release release;
              r = compose::transfer_layer(a.avatar, to.avatar, *to.rig, o);
            }
            return py::dict("name"_a = r.name, "report"_a = to_python(compose::to_json(r.report)));
          },
          "Copies layer `layer` onto avatar `to` (in place; dama transfer): stacked, refined "
          "(on `device`: cpu, cuda, cuda:N or auto), checked",
          "layer"_a, "to"_a, "name"_a = "", "replace"_a = std::vector<std::string>{},
          "order"_a = std::vector<std::string>{}, "refine"_a = true,
          "gap"_a = compose::kDefaultStackGap, "iterations"_a = 200, "device"_a = "auto")
      .def(
          "reorder",
          [](Avatar& a, const std::vector<std::string>& order,
             const std::vector<std::string>& refine, double gap, int iterations,
             const std::string& device) {
            render::select_device(device, "device");  // refused before the avatar changes
            compose::reorder_layers(a.avatar, order);
            return restack(a, refine, gap, iterations, device);
          },
          "Reorders layers in place (dama layers --order), restacks, refines the layers named in "
          "`refine` (on `device`) and checks",
          "order"_a, "refine"_a = std::vector<std::string>{}, "gap"_a = compose::kDefaultStackGap,
          "iterations"_a = 200, "device"_a = "auto")
      .def(
          "remove",
          [](Avatar& a, const std::string& name, double gap) {
            compose::remove_layer(a.avatar, name);
            return restack(a, {}, gap, 0);
          },
          "Removes a layer in place (dama layers --remove), restacks and checks", "name"_a,
          "gap"_a = compose::kDefaultStackGap)
      .def(
          "mesh",
          [](const Avatar& a, const std::vector<std::string>& layers, double inflation) {
            avatar::GarmentMeshOptions options;
            options.inflation = inflation;
            const auto indices = avatar::garment_layer_indices(a.avatar, layers);
            std::vector<avatar::GarmentMesh> meshes;
            {
              py::gil_scoped_release release;
              meshes =
                  avatar::extract_garment_meshes(a.avatar, indices, a.posed(), *a.rig, options);
            }
            py::list out;
            for (const auto& mesh : meshes) out.append(mesh_dict(mesh));
            return out;
          },
          "Simulation-ready garment meshes (dama mesh), checked against the body and the layers "
          "below; empty `layers`: every garment",
          "layers"_a = std::vector<std::string>{}, "inflation"_a = 0.002)
      .def(
          "save",
          [](const Avatar& a, const fs::path& path, bool overwrite) {
            py::gil_scoped_release release;
            compose::write_composed_avatar(
                path, a.avatar, *a.rig, {{"operation", "python"}, {"from", a.source}}, overwrite);
          },
          "Writes the avatar directory (atomically: a temporary name, then renamed)", "path"_a,
          "overwrite"_a = false)
      .def("__repr__", [](const Avatar& a) {
        std::string names;
        for (const auto& l : a.avatar.layers) names += (names.empty() ? "" : ", ") + l.name;
        return "dama.Avatar('" + a.source + "', layers=[" + names + "])";
      });
}

}  // namespace

void bind_avatar(py::module_& m) {
  m.def("reconstruct", &reconstruct,
        "dama reconstruct: dataset → avatar directory. config: a dict overriding the preset "
        "(docs/reconstruction.md); progress(stage, done, total, values) is called between "
        "iterations (raise from it, or press Ctrl-C, to stop; resume=True continues); device: "
        "cpu, cuda, cuda:N or auto, where the optimisation loops run",
        "data"_a, "out"_a, "preset"_a = "fast", "config"_a = py::none(), "resume"_a = false,
        "progress"_a = py::none(), "body_model"_a = "", "device"_a = "auto");
  m.def(
      "evaluate",
      [](const fs::path& avatar_dir, const fs::path& data, const std::string& lpips_model,
         const std::string& renders, const std::string& body_model, const std::string& device) {
        eval::EvalOptions o;
        o.lpips_model = lpips_model;
        o.renders_dir = renders;
        o.body_model_path = body_model;
        o.device = device;
        PythonProgress observe;
        eval::EvalResult r;
        {
          py::gil_scoped_release release;
          r = eval::evaluate(avatar::load_avatar(avatar_dir), data, o);
        }
        return to_python(eval::to_json(r));
      },
      "dama eval: every metric of an avatar directory against a dataset, as a dict", "avatar"_a,
      "data"_a, "lpips_model"_a = "", "renders"_a = "", "body_model"_a = "", "device"_a = "auto");
  bind_avatar_class(m);
}

}  // namespace dama::python
