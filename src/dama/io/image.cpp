#include "dama/io/image.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/io/jpeg.h"
#include "dama/io/tensor_checks.h"

// The single definition of stb's implementation in dama.
#define STB_IMAGE_IMPLEMENTATION
#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STBI_FAILURE_USERMSG
// PNG only: JPEG goes to libjpeg-turbo (jpeg.h), and stb's other decoders are not needed (its
// last-resort TGA loader took any unrecognised bytes for an image: 52 bytes became 2080 x 6188
// zeros, decoded for seconds).
#define STBI_ONLY_PNG
#include <stb_image.h>
#include <stb_image_write.h>

namespace fs = std::filesystem;

namespace dama::io {
namespace {

struct StbFree {
  void operator()(void* p) const { stbi_image_free(p); }
};

void require_file(const fs::path& path) {
  std::error_code ec;
  require(fs::exists(path, ec), path.string(), "file not found");
  require(fs::is_regular_file(path, ec), path.string(), "not a regular file");
}

std::string failure(const char* what) {
  const char* reason = stbi_failure_reason();
  return std::string(what) + ": " + (reason ? reason : "unknown reason");
}

int checked_size(const std::string& bytes, const std::string& source) {
  require(!bytes.empty(), source, "empty file");
  require(bytes.size() < static_cast<std::size_t>(INT32_MAX), source, "file too large");
  return static_cast<int>(bytes.size());
}

// (H,W,C) or (H,W) tensor → contiguous (H,W,C) uint8, C in 1..4.
at::Tensor to_bytes(const at::Tensor& image, const std::string& source) {
  require(image.defined(), source, "cannot write an undefined image");
  at::Tensor t = image.cpu();
  if (t.dim() == 2) t = t.unsqueeze(2);
  require(t.dim() == 3 && t.size(2) >= 1 && t.size(2) <= 4, source,
          "image must be (H,W,C) with C = 1..4, got " + detail::sizes_text(t.sizes()));
  require(t.size(0) > 0 && t.size(1) > 0, source, "image has no pixels");
  if (t.scalar_type() == at::kByte) return t.contiguous();
  require(
      at::isFloatingType(t.scalar_type()), source,
      std::string("image must be float in [0,1] or uint8, got ") + at::toString(t.scalar_type()));
  const at::Tensor f = t.to(at::kFloat).contiguous();
  at::Tensor out = at::empty(f.sizes(), at::TensorOptions().dtype(at::kByte));
  const float* src = f.data_ptr<float>();
  std::uint8_t* dst = out.data_ptr<std::uint8_t>();
  const std::int64_t n = f.numel();
  for (std::int64_t i = 0; i < n; ++i) {
    const float v = std::isfinite(src[i]) ? std::clamp(src[i], 0.0f, 1.0f) : 0.0f;
    dst[i] = static_cast<std::uint8_t>(std::lround(v * 255.0f));
  }
  return out;
}

// stb grows its buffer to a chunk's declared length before it reads the chunk: a few hundred
// bytes that declare a gigabyte would be allocated first. Every chunk must fit in the file.
void require_png_chunks_inside(const std::string& bytes, const std::string& source) {
  constexpr std::size_t kSignature = 8, kChunkFrame = 12;  // length, type, CRC
  if (bytes.size() < kSignature || bytes.compare(0, kSignature, "\x89PNG\r\n\x1a\n") != 0) return;
  std::size_t at = kSignature;
  while (at + 4 <= bytes.size()) {  // a length that stb reads, even with the rest of the frame cut
    const auto* p = reinterpret_cast<const unsigned char*>(bytes.data() + at);
    const std::uint64_t length = (std::uint64_t(p[0]) << 24) | (p[1] << 16) | (p[2] << 8) | p[3];
    const std::size_t left = bytes.size() - at;
    require(left >= kChunkFrame && length <= left - kChunkFrame, source,
            "PNG chunk '" + bytes.substr(at + 4, 4) + "' at byte " + std::to_string(at) +
                " declares " + std::to_string(length) + " bytes, more than the file holds");
    if (bytes.compare(at + 4, 4, "IEND") == 0) return;  // stb reads nothing after it
    at += kChunkFrame + length;
  }
}

// Decoded images become (H,W,C) float32 tensors: refuse a header whose size would need more than
// 2^28 values (1 GiB) before stb allocates it (a small file can declare a huge image).
void require_plausible_size(const stbi_uc* data, int len, const std::string& source) {
  int w = 0, h = 0, c = 0;
  if (!stbi_info_from_memory(data, len, &w, &h, &c)) return;  // stb's own error follows
  require(std::int64_t(w) * h * std::max(c, 1) <= (std::int64_t(1) << 28), source,
          "image of " + std::to_string(w) + " x " + std::to_string(h) + " x " + std::to_string(c) +
              " values is too large (more than 2^28)");
}

void append_bytes(void* context, void* data, int size) {
  static_cast<std::string*>(context)->append(static_cast<const char*>(data), size);
}

std::string encode(const at::Tensor& bytes, bool jpeg, int quality, const std::string& source) {
  const int h = static_cast<int>(bytes.size(0));
  const int w = static_cast<int>(bytes.size(1));
  const int c = static_cast<int>(bytes.size(2));
  std::string encoded;
  const int ok = jpeg ? stbi_write_jpg_to_func(append_bytes, &encoded, w, h, c,
                                               bytes.data_ptr<std::uint8_t>(), quality)
                      : stbi_write_png_to_func(append_bytes, &encoded, w, h, c,
                                               bytes.data_ptr<std::uint8_t>(), w * c);
  require(ok != 0, source, jpeg ? "JPEG encoding failed" : "PNG encoding failed");
  return encoded;
}

void write_encoded(const fs::path& path, const at::Tensor& bytes, bool jpeg, int quality) {
  write_file_atomic(path, encode(bytes, jpeg, quality, path.string()));
}

}  // namespace

at::Tensor decode_image(const std::string& bytes, const std::string& source) {
  const int len = checked_size(bytes, source);
  if (detail::is_jpeg(bytes)) return detail::decode_jpeg(bytes, source);
  const auto* data = reinterpret_cast<const stbi_uc*>(bytes.data());
  require_png_chunks_inside(bytes, source);
  require_plausible_size(data, len, source);
  int w = 0, h = 0, c = 0;
  if (stbi_is_16_bit_from_memory(data, len)) {
    std::unique_ptr<stbi_us, StbFree> pixels(stbi_load_16_from_memory(data, len, &w, &h, &c, 0));
    require(pixels != nullptr, source, failure("cannot decode image"));
    at::Tensor out = at::empty({h, w, c}, at::TensorOptions().dtype(at::kFloat));
    float* dst = out.data_ptr<float>();
    const std::int64_t n = std::int64_t(h) * w * c;
    for (std::int64_t i = 0; i < n; ++i) dst[i] = pixels.get()[i] / 65535.0f;
    return out;
  }
  std::unique_ptr<stbi_uc, StbFree> pixels(stbi_load_from_memory(data, len, &w, &h, &c, 0));
  require(pixels != nullptr, source, failure("cannot decode image"));
  at::Tensor out = at::empty({h, w, c}, at::TensorOptions().dtype(at::kFloat));
  float* dst = out.data_ptr<float>();
  const std::int64_t n = std::int64_t(h) * w * c;
  for (std::int64_t i = 0; i < n; ++i) dst[i] = pixels.get()[i] / 255.0f;
  return out;
}

at::Tensor read_image(const fs::path& path) {
  return decode_image(read_file(path), path.string());
}

void write_png(const fs::path& path, const at::Tensor& image) {
  write_encoded(path, to_bytes(image, path.string()), false, 0);
}

std::string encode_png(const at::Tensor& image) {
  return encode(to_bytes(image, "PNG image"), false, 0, "PNG image");
}

void write_jpeg(const fs::path& path, const at::Tensor& image, int quality) {
  require(quality >= 1 && quality <= 100, path.string(), "JPEG quality must be 1..100");
  const at::Tensor bytes = to_bytes(image, path.string());
  require(bytes.size(2) != 2 && bytes.size(2) != 4, path.string(), "JPEG has no alpha channel");
  write_encoded(path, bytes, true, quality);
}

at::Tensor read_label_png(const fs::path& path) {
  const std::string bytes = read_file(path);
  const int len = checked_size(bytes, path.string());
  require(!detail::is_jpeg(bytes), path.string(),
          "label mask must be a PNG of label ids, this is a JPEG (lossy: its labels would blur)");
  const auto* data = reinterpret_cast<const stbi_uc*>(bytes.data());
  require_png_chunks_inside(bytes, path.string());
  require_plausible_size(data, len, path.string());
  int w = 0, h = 0, c = 0;
  const bool known = stbi_info_from_memory(data, len, &w, &h, &c) != 0;  // before failure() reads
  require(known, path.string(), failure("cannot decode label image"));
  require(!stbi_is_16_bit_from_memory(data, len), path.string(),
          "label mask must be an 8-bit PNG, this one is 16-bit");
  require(c == 1, path.string(),
          "label mask must be a single-channel (grey) PNG of label ids, this one has " +
              std::to_string(c) + " channels");
  std::unique_ptr<stbi_uc, StbFree> pixels(stbi_load_from_memory(data, len, &w, &h, &c, 1));
  require(pixels != nullptr, path.string(), failure("cannot decode label image"));
  at::Tensor out = at::empty({h, w}, at::TensorOptions().dtype(at::kByte));
  std::copy_n(pixels.get(), std::size_t(h) * w, out.data_ptr<std::uint8_t>());
  return out;
}

void write_label_png(const fs::path& path, const at::Tensor& labels) {
  const std::string source = path.string();
  require(labels.defined(), source, "cannot write undefined labels");
  at::Tensor t = labels.cpu();
  if (t.dim() == 3 && t.size(2) == 1) t = t.squeeze(2);
  require(t.dim() == 2, source, "labels must be (H,W), got " + detail::sizes_text(t.sizes()));
  require(t.scalar_type() == at::kByte, source,
          std::string("labels must be uint8, got ") + at::toString(t.scalar_type()));
  write_encoded(path, to_bytes(t, source), false, 0);
}

ImageInfo read_image_info(const fs::path& path) {
  require_file(path);
  const std::string bytes = read_file(path);
  if (detail::is_jpeg(bytes)) {
    const auto jpeg = detail::read_jpeg_header(bytes, path.string());
    return {jpeg.width, jpeg.height, jpeg.channels, false};
  }
  const int len = checked_size(bytes, path.string());
  const auto* data = reinterpret_cast<const stbi_uc*>(bytes.data());
  ImageInfo info;
  const bool known = stbi_info_from_memory(data, len, &info.width, &info.height, &info.channels);
  require(known, path.string(), failure("cannot read image header"));
  info.is_16_bit = stbi_is_16_bit_from_memory(data, len) != 0;
  return info;
}

}  // namespace dama::io
