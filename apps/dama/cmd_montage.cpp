// dama montage: a grid of images (and label masks in display colours) for figures.
#include <ATen/ATen.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <memory>

#include "command.h"
#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/io/image.h"
#include "dama/io/montage.h"

namespace {

struct Options {
  std::vector<std::string> inputs;
  std::string out;
  int cols = 4;
  double scale = 1.0;
  int gap = 4;
};

// A single-channel 8-bit PNG whose values are all label ids is drawn in the label colours.
at::Tensor load_cell(const std::string& path) {
  const dama::io::ImageInfo info = dama::io::read_image_info(path);
  if (info.channels == 1 && !info.is_16_bit) {
    const at::Tensor labels = dama::io::read_label_png(path);
    if (labels.numel() == 0 || labels.max().item<int>() < dama::kNumLabels) {
      return dama::io::colorize_labels(labels);
    }
  }
  return dama::io::read_image(path);
}

void run(const Options& o) {
  std::string ext = std::filesystem::path(o.out).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  const bool jpeg = ext == ".jpg" || ext == ".jpeg";
  dama::require(jpeg || ext == ".png", o.out, "the montage is written as .png, .jpg or .jpeg");
  std::vector<at::Tensor> cells;
  for (const auto& path : o.inputs) cells.push_back(load_cell(path));
  const at::Tensor montage = dama::io::tile_images(cells, o.cols, o.scale, o.gap);
  if (jpeg) {
    dama::io::write_jpeg(o.out, montage.index({"...", at::indexing::Slice(0, 3)}));
  } else {
    dama::io::write_png(o.out, montage);
  }
}

void setup(CLI::App& app) {
  auto o = std::make_shared<Options>();
  app.add_option("images", o->inputs,
                 "images in row-major order; label masks are drawn in label colours")
      ->required();
  app.add_option("--out", o->out, "output image (.png, or .jpg/.jpeg)")->required();
  app.add_option("--cols", o->cols, "columns (default 4)");
  app.add_option("--scale", o->scale, "scale of every image (default 1)")
      ->check(dama::cli::finite_in(0.01, 16));
  app.add_option("--gap", o->gap, "pixels between cells (default 4)");
  app.callback([o] { run(*o); });
}

const dama::cli::Registration reg("montage", "tile images and label masks into one PNG", setup);

}  // namespace
