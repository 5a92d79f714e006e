// dama info PATH: a readable summary of a dataset folder, an avatar folder, or one file
// (.npz/.npy arrays, .ply header, .obj mesh, PNG/JPEG image).
#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "command.h"
#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/labels.h"
#include "dama/io/dataset.h"
#include "dama/io/image.h"
#include "dama/io/mesh_io.h"
#include "dama/io/npz.h"
#include "dama/io/ply.h"

namespace fs = std::filesystem;

namespace {

std::string lower_extension(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return ext;
}

std::string fixed(double v, int digits) {
  if (std::abs(v) < 0.5 * std::pow(10.0, -digits)) v = 0;  // no "-0.000"
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

std::string pad(const std::string& s, std::size_t width) {
  return s.size() >= width ? s + " " : s + std::string(width - s.size(), ' ');
}

void print_arrays(std::ostream& out, const std::vector<dama::io::NpyInfo>& infos,
                  const std::string& indent) {
  std::size_t width = 4;
  for (const auto& i : infos) width = std::max(width, i.key.size() + 2);
  for (const auto& i : infos) {
    out << indent << pad(i.key.empty() ? "(array)" : i.key, width) << pad(i.descr, 7)
        << dama::io::shape_string(i.shape) << (i.fortran_order ? "  fortran order" : "") << '\n';
  }
}

void info_npz(std::ostream& out, const fs::path& path) {
  const auto infos = dama::io::inspect_npz(path);
  out << path.string() << ": npz archive, " << infos.size() << " arrays\n";
  print_arrays(out, infos, "  ");
}

void info_npy(std::ostream& out, const fs::path& path) {
  out << path.string() << ": npy array\n";
  print_arrays(out, {dama::io::inspect_npy(path)}, "  ");
}

void info_ply(std::ostream& out, const fs::path& path) {
  const dama::io::PlyHeader h = dama::io::read_ply_header(path);
  dama::io::read_ply_mesh(path);  // the whole file: counts, indices and values checked
  out << path.string() << ": PLY, " << dama::io::ply_format_name(h.format) << ", "
      << fs::file_size(path) << " bytes\n";
  for (const auto& c : h.comments) out << "  comment " << c << '\n';
  // Binary files without lists have a known size: say when the data is cut short.
  bool fixed_rows = h.format != dama::io::PlyFormat::kAscii;
  std::uintmax_t expected = h.data_offset;
  for (const auto& e : h.elements) {
    std::uintmax_t row = 0;
    for (const auto& p : e.properties) {
      fixed_rows = fixed_rows && !p.is_list;
      row += dama::io::ply_type_size(p.type);
    }
    expected += row * static_cast<std::uintmax_t>(e.count);
  }
  for (const auto& e : h.elements) {
    out << "  element " << e.name << ": " << e.count << (e.count == 1 ? " row" : " rows") << '\n';
    // One line per list, one per run of scalar properties of the same type.
    for (std::size_t k = 0; k < e.properties.size(); ++k) {
      const auto& p = e.properties[k];
      out << "    ";
      if (p.is_list) {
        out << "list " << dama::io::ply_type_name(p.count_type) << ' '
            << dama::io::ply_type_name(p.type) << ' ' << p.name << '\n';
        continue;
      }
      out << dama::io::ply_type_name(p.type) << ' ' << p.name;
      while (k + 1 < e.properties.size() && !e.properties[k + 1].is_list &&
             e.properties[k + 1].type == p.type) {
        out << ' ' << e.properties[++k].name;
      }
      out << '\n';
    }
  }
  if (fixed_rows && fs::file_size(path) < expected) {
    out << "  TRUNCATED: the header needs " << expected << " bytes\n";
  }
}

void info_obj(std::ostream& out, const fs::path& path) {
  const dama::io::MeshData m = dama::io::read_obj(path);
  dama::require(m.vertices.size(0) > 0, path.string(), "no vertices: not an OBJ mesh");
  out << path.string() << ": OBJ mesh, " << m.vertices.size(0) << " vertices, " << m.faces.size(0)
      << " triangles" << (m.colors.defined() ? ", vertex colours" : "")
      << (m.normals.defined() ? ", normals" : "") << '\n';
}

void info_image(std::ostream& out, const fs::path& path) {
  const dama::io::ImageInfo i = dama::io::read_image_info(path);
  dama::io::read_image(path);  // decoded, so that a corrupt file is reported
  static const char* const kinds[] = {"", "grey", "grey+alpha", "RGB", "RGBA"};
  out << path.string() << ": image " << i.width << "x" << i.height << ", " << i.channels
      << " channel" << (i.channels == 1 ? "" : "s") << " ("
      << (i.channels >= 1 && i.channels <= 4 ? kinds[i.channels] : "?") << "), "
      << (i.is_16_bit ? 16 : 8) << "-bit\n";
}

void info_dataset(std::ostream& out, const fs::path& dir) {
  const dama::io::Dataset d = dama::io::read_dataset(dir);
  const auto train = d.split_indices("train");
  const auto test = d.split_indices("test");
  out << dir.string() << ": dataset (version " << d.version << "), " << d.views.size()
      << " cameras (" << train.size() << " train, " << test.size() << " test)\n";
  out << "  labels:";
  for (std::size_t i = 0; i < d.labels.size(); ++i) out << ' ' << i << ' ' << d.labels[i];
  out << "\n  body: " << d.body.model;
  if (!d.body.model_path.empty()) out << " (" << d.body.model_path << ")";
  out << ", params " << d.body.params << ":";
  for (const auto& a : dama::io::inspect_npz(d.body_params_path())) {
    out << ' ' << a.key << dama::io::shape_string(a.shape);
  }
  out << "\n  cameras:\n";
  std::size_t name_w = 6, image_w = 7;
  for (const auto& v : d.views) {
    name_w = std::max(name_w, v.camera.name.size() + 2);
    image_w = std::max(image_w, v.image.size() + 2);
  }
  out << "    " << pad("name", name_w) << pad("split", 7) << pad("size", 11) << pad("fx", 9)
      << pad("centre (world)", 26) << pad("image", image_w) << "mask\n";
  for (const auto& v : d.views) {
    const auto c = v.camera.centre();
    const std::string centre = fixed(c.x, 3) + " " + fixed(c.y, 3) + " " + fixed(c.z, 3);
    out << "    " << pad(v.camera.name, name_w) << pad(v.split, 7)
        << pad(std::to_string(v.camera.width) + "x" + std::to_string(v.camera.height), 11)
        << pad(fixed(v.camera.fx(), 1), 9) << pad(centre, 26) << pad(v.image, image_w)
        << (v.mask.empty() ? "-" : v.mask) << '\n';
  }

  std::vector<std::int64_t> histogram(256, 0);
  std::int64_t pixels = 0;
  int masks = 0;
  for (int i = 0; i < static_cast<int>(d.views.size()); ++i) {
    if (d.views[i].mask.empty()) continue;
    const at::Tensor m = d.load_mask(i);
    const std::uint8_t* p = m.data_ptr<std::uint8_t>();
    for (std::int64_t k = 0; k < m.numel(); ++k) ++histogram[p[k]];
    pixels += m.numel();
    ++masks;
  }
  out << "  label histogram over " << masks << " masks (" << pixels << " pixels):\n";
  for (std::size_t id = 0; id < d.labels.size(); ++id) {
    const double share = pixels ? 100.0 * histogram[id] / pixels : 0.0;
    out << "    " << pad(std::to_string(id), 3) << pad(d.labels[id], 12)
        << pad(std::to_string(histogram[id]), 12) << fixed(share, 2) << " %\n";
  }
}

std::string json_brief(const dama::Json& v) {
  const std::string text = v.dump();
  if (text.size() <= 72) return text;
  if (v.is_object()) return "{" + std::to_string(v.size()) + " fields}";
  if (v.is_array()) return "[" + std::to_string(v.size()) + " items]";
  return text.substr(0, 69) + "...";
}

std::vector<fs::path> sorted_files(const fs::path& dir, const std::string& ext) {
  std::vector<fs::path> files;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return files;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && lower_extension(e.path()) == ext) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

void info_avatar(std::ostream& out, const fs::path& dir) {
  const dama::Json a = dama::read_json(dir / "avatar.json");
  dama::require(a.is_object(), (dir / "avatar.json").string(), "must hold a JSON object");
  out << dir.string() << ": avatar\n";
  for (const auto& [key, value] : a.items()) {
    if (key != "layers") out << "  " << key << ": " << json_brief(value) << '\n';
  }
  if (a.contains("layers") && a.at("layers").is_array()) {
    out << "  layers (" << a.at("layers").size() << "):\n";
    for (const auto& layer : a.at("layers")) {
      out << "   ";
      if (layer.is_object()) {
        for (const auto& [key, value] : layer.items())
          out << ' ' << key << '=' << json_brief(value);
      } else {
        out << ' ' << json_brief(layer);
      }
      out << '\n';
    }
  }
  for (const auto& f : sorted_files(dir / "layers", ".npz")) {
    const auto infos = dama::io::inspect_npz(f);
    std::int64_t count = -1;
    for (const auto& i : infos) {
      if (!i.shape.empty()) count = std::max(count, i.shape[0]);
    }
    out << "  layers/" << f.filename().string() << ": " << count << " Gaussians\n";
    print_arrays(out, infos, "    ");
  }
  for (const auto& f : sorted_files(dir / "export", ".ply")) {
    const dama::io::PlyHeader h = dama::io::read_ply_header(f);
    const dama::io::PlyElement* v = h.find("vertex");
    out << "  export/" << f.filename().string() << ": " << (v ? v->count : 0) << " splats\n";
  }
  for (const auto& f : sorted_files(dir / "meshes", ".obj")) {
    out << "  meshes/" << f.filename().string() << '\n';
  }
}

void run(const std::string& path_text) {
  const fs::path path(path_text);
  std::error_code ec;
  dama::require(fs::exists(path, ec), path_text, "not found");
  std::ostringstream out;
  if (fs::is_directory(path, ec)) {
    if (fs::exists(path / "scene.json", ec)) {
      info_dataset(out, path);
    } else if (fs::exists(path / "avatar.json", ec)) {
      info_avatar(out, path);
    } else {
      throw dama::Error(path_text,
                        "folder has neither scene.json (dataset) nor avatar.json (avatar)");
    }
  } else {
    const std::string ext = lower_extension(path);
    if (ext == ".npz") {
      info_npz(out, path);
    } else if (ext == ".npy") {
      info_npy(out, path);
    } else if (ext == ".ply") {
      info_ply(out, path);
    } else if (ext == ".obj") {
      info_obj(out, path);
    } else if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") {
      info_image(out, path);
    } else {
      throw dama::Error(path_text,
                        "unknown file type (dama info reads dataset and avatar folders, .npz, "
                        ".npy, .ply, .obj, .png, .jpg)");
    }
  }
  std::cout << out.str() << std::flush;
}

void setup(CLI::App& app) {
  auto path = std::make_shared<std::string>();
  app.add_option("path", *path, "dataset folder, avatar folder, or .npz/.npy/.ply/.obj/image file")
      ->required();
  app.callback([path] { run(*path); });
}

const dama::cli::Registration reg(
    "info", "summarise a dataset, an avatar, or an npz/npy/ply/obj/image file", setup);

}  // namespace
