#pragma once
// Images on disk: PNG (stb) and JPEG (libjpeg-turbo) in, PNG (and JPEG previews) out. In memory
// images are (H,W,C) float32 in [0,1] (DESIGN.md §3); label masks are (H,W) uint8 label ids. Every
// reader error is a dama::Error naming the file; every writer is atomic.
#include <ATen/core/Tensor.h>

#include <filesystem>
#include <string>

namespace dama::io {

// 8- or 16-bit PNG or 8-bit JPEG → (H,W,C) float32 in [0,1], C = the file's channel count,
// 1..4 (grey, grey+alpha, RGB, RGBA). Any other format is an error.
at::Tensor read_image(const std::filesystem::path& path);
// The same from the file's bytes in memory (an embedded texture); errors name `source`.
at::Tensor decode_image(const std::string& bytes, const std::string& source);

// (H,W,C) float32 in [0,1] (clamped, rounded to 8 bits), C = 1..4; (H,W) is taken as C = 1.
// A uint8 tensor is written as is.
void write_png(const std::filesystem::path& path, const at::Tensor& image);
// The PNG file write_png would write, in memory (errors name "PNG image").
std::string encode_png(const at::Tensor& image);
// Same input as write_png; quality 1..100. For previews; datasets use PNG.
void write_jpeg(const std::filesystem::path& path, const at::Tensor& image, int quality = 95);

// 8-bit single-channel PNG → (H,W) uint8. Palette, RGB and 16-bit files are errors.
at::Tensor read_label_png(const std::filesystem::path& path);
// (H,W) uint8 (or (H,W,1)) → 8-bit grey PNG.
void write_label_png(const std::filesystem::path& path, const at::Tensor& labels);

// Size and channel count from the file header, without decoding the pixels.
struct ImageInfo {
  int width = 0;
  int height = 0;
  int channels = 0;  // as stored: 1 grey, 2 grey+alpha, 3 RGB, 4 RGBA (a palette PNG reports 3/4)
  bool is_16_bit = false;
};
ImageInfo read_image_info(const std::filesystem::path& path);

}  // namespace dama::io
