#pragma once
// JPEG decoding through libjpeg-turbo (fuzzed upstream; stb's decoder of Debian's version
// overflowed its Huffman tables on a crafted file). Internal to dama_io: image.h is the API.
#include <ATen/core/Tensor.h>

#include <string>

namespace dama::io::detail {

// The bytes start with JPEG's start-of-image marker.
bool is_jpeg(const std::string& bytes);

struct JpegHeader {
  int width = 0;
  int height = 0;
  int channels = 0;  // 1 grey, 3 colour
};

// The header alone. Throws dama::Error(source, ...) for a malformed header, a CMYK file, a
// size over 2^28 values, or a file too short to hold its declared size (truncated).
JpegHeader read_jpeg_header(const std::string& bytes, const std::string& source);

// (H,W,C) float32 in [0,1], C = 1 or 3. Every libjpeg warning (corrupt or missing data) is an
// error: no half-decoded image is returned.
at::Tensor decode_jpeg(const std::string& bytes, const std::string& source);

}  // namespace dama::io::detail
