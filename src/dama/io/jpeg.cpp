#include "dama/io/jpeg.h"

#include <ATen/ATen.h>

#include <csetjmp>
#include <cstdint>
#include <cstdio>
#include <vector>

#include "dama/core/error.h"

#include <jpeglib.h>  // after <cstdio>: it uses FILE and size_t without including them

namespace dama::io::detail {
namespace {

// libjpeg reports errors through a callback that must not return: it jumps back to the
// setjmp in `run`, with the message kept here. Warnings (corrupt data) jump too.
struct ErrorManager {
  jpeg_error_mgr base;
  std::jmp_buf back;
  char message[JMSG_LENGTH_MAX];
};

void jump_back(j_common_ptr cinfo) {
  auto* e = reinterpret_cast<ErrorManager*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, e->message);
  std::longjmp(e->back, 1);
}

void fail_on_warning(j_common_ptr cinfo, int level) {
  if (level < 0) jump_back(cinfo);
}

// A progressive file of a few kilobytes can hold thousands of scans, each a pass over the whole
// image; libjpeg-turbo's own limit for untrusted files is 500.
constexpr int kMaxScans = 500;

void limit_scans(j_common_ptr cinfo) {
  const auto* d = reinterpret_cast<j_decompress_ptr>(cinfo);
  if (d->input_scan_number <= kMaxScans) return;
  auto* e = reinterpret_cast<ErrorManager*>(cinfo->err);
  std::snprintf(e->message, sizeof e->message, "more than %d scans", kMaxScans);
  std::longjmp(e->back, 1);
}

struct Decoded {
  JpegHeader header;
  std::vector<std::uint8_t> pixels;  // (H,W,C) uint8, empty when only the header was read
};

void check_header(const jpeg_decompress_struct& d, std::size_t file_bytes,
                  const std::string& source) {
  const std::string size = std::to_string(d.image_width) + " x " + std::to_string(d.image_height);
  require(d.jpeg_color_space != JCS_CMYK && d.jpeg_color_space != JCS_YCCK, source,
          "CMYK JPEG is not supported (convert it to RGB)");
  require(std::uint64_t(d.image_width) * d.image_height * 3 <= (std::uint64_t(1) << 28), source,
          "image of " + size + " pixels is too large (more than 2^28 values)");
  // Huffman-coded JPEG spends at least one bit on every 8 x 8 block of its full-resolution
  // component: a shorter file is truncated (libjpeg would fill in the rest, for seconds when a
  // few hundred bytes declare thousands of pixels a side).
  const std::uint64_t least = std::uint64_t(d.image_width / 8) * (d.image_height / 8) / 8;
  require(file_bytes >= least, source,
          "JPEG of " + size + " pixels is truncated: its coded data needs at least " +
              std::to_string(least) + " bytes, the file has " + std::to_string(file_bytes));
}

// Returns false with e.message set when libjpeg failed. No C++ object with a destructor lives
// in a frame that longjmp leaves: `out` belongs to the caller.
bool run(const std::string& bytes, bool pixels, const std::string& source, Decoded& out,
         ErrorManager& e) {
  jpeg_decompress_struct d;
  d.err = jpeg_std_error(&e.base);
  e.base.error_exit = jump_back;
  e.base.emit_message = fail_on_warning;
  jpeg_progress_mgr progress{};
  progress.progress_monitor = limit_scans;
  if (setjmp(e.back)) {
    jpeg_destroy_decompress(&d);
    return false;
  }
  jpeg_create_decompress(&d);
  d.progress = &progress;
  jpeg_mem_src(&d, reinterpret_cast<const unsigned char*>(bytes.data()),
               static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&d, TRUE);
  out.header = {static_cast<int>(d.image_width), static_cast<int>(d.image_height),
                d.jpeg_color_space == JCS_GRAYSCALE ? 1 : 3};
  try {
    check_header(d, bytes.size(), source);
  } catch (...) {
    jpeg_destroy_decompress(&d);
    throw;
  }
  if (pixels) {
    d.out_color_space = out.header.channels == 1 ? JCS_GRAYSCALE : JCS_RGB;
    jpeg_start_decompress(&d);
    const std::size_t row = std::size_t(d.output_width) * d.output_components;
    out.pixels.resize(row * d.output_height);
    while (d.output_scanline < d.output_height) {
      JSAMPROW at = out.pixels.data() + row * d.output_scanline;
      jpeg_read_scanlines(&d, &at, 1);
    }
    jpeg_finish_decompress(&d);
  }
  jpeg_destroy_decompress(&d);
  return true;
}

Decoded read(const std::string& bytes, bool pixels, const std::string& source) {
  Decoded out;
  ErrorManager e{};
  const bool ok = run(bytes, pixels, source, out, e);
  require(ok, source, std::string("cannot decode JPEG: ") + e.message);
  return out;
}

}  // namespace

bool is_jpeg(const std::string& bytes) {
  return bytes.size() >= 3 && static_cast<unsigned char>(bytes[0]) == 0xFF &&
         static_cast<unsigned char>(bytes[1]) == 0xD8 &&
         static_cast<unsigned char>(bytes[2]) == 0xFF;
}

JpegHeader read_jpeg_header(const std::string& bytes, const std::string& source) {
  return read(bytes, false, source).header;
}

at::Tensor decode_jpeg(const std::string& bytes, const std::string& source) {
  const Decoded d = read(bytes, true, source);
  const auto& h = d.header;
  at::Tensor out = at::empty({h.height, h.width, h.channels}, at::kFloat);
  float* dst = out.data_ptr<float>();
  for (std::size_t i = 0; i < d.pixels.size(); ++i) dst[i] = d.pixels[i] / 255.0f;
  return out;
}

}  // namespace dama::io::detail
