// Images: PNG/JPEG round trips, PNGs from an independent (Python zlib) encoder, bad input.
#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/io/image.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace dama;

namespace {

// Random (H,W,C) image already on the 8-bit grid, so a PNG round trip is exact.
at::Tensor quantised_image(int h, int w, int c, int seed) {
  at::manual_seed(seed);
  return at::randint(0, 256, {h, w, c}, at::kLong).to(at::kFloat) / 255.0f;
}

int files_in(const fs::path& dir) {
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

// A minimal PNG encoder in Python (zlib, filter 0), independent of stb.
const char* kPythonPng = R"PY(
import struct, zlib
def chunk(kind, data):
    c = struct.pack('>I', len(data)) + kind + data
    return c + struct.pack('>I', zlib.crc32(kind + data) & 0xffffffff)
def png(path, w, h, bit_depth, color_type, rows, palette=None):
    out = b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', w, h, bit_depth, color_type, 0, 0, 0))
    if palette is not None:
        out += chunk(b'PLTE', palette)
    out += chunk(b'IDAT', zlib.compress(b''.join(b'\x00' + r for r in rows)))
    out += chunk(b'IEND', b'')
    open(path, 'wb').write(out)
)PY";

std::string py_path(const fs::path& p) {
  return "r'" + p.string() + "'";
}

}  // namespace

TEST(Png, RoundTripGreyRgbRgbaExact) {
  test::TempDir dir;
  for (int c : {1, 2, 3, 4}) {
    const at::Tensor img = quantised_image(7, 11, c, c);
    const fs::path p = dir / ("img" + std::to_string(c) + ".png");
    io::write_png(p, img);
    const at::Tensor back = io::read_image(p);
    EXPECT_EQ(back.scalar_type(), at::kFloat);
    EXPECT_EQ(back.sizes(), img.sizes()) << c;
    EXPECT_TRUE(at::equal(back, img)) << "channels " << c;
    const io::ImageInfo info = io::read_image_info(p);
    EXPECT_EQ(info.width, 11);
    EXPECT_EQ(info.height, 7);
    EXPECT_EQ(info.channels, c);
    EXPECT_FALSE(info.is_16_bit);
  }
  EXPECT_EQ(files_in(dir.path()), 4) << "temporary files left behind";
}

TEST(Png, ClampsAndRoundsFloats) {
  test::TempDir dir;
  const at::Tensor img = at::tensor({-0.5f, 0.0f, 0.5f, 1.0f, 2.0f, 0.9999f}).reshape({1, 2, 3});
  io::write_png(dir / "c.png", img);
  const at::Tensor back = io::read_image(dir / "c.png") * 255.0f;
  const at::Tensor want = at::tensor({0.f, 0.f, 128.f, 255.f, 255.f, 255.f}).reshape({1, 2, 3});
  EXPECT_TRUE(at::allclose(back, want, 0, 1e-3)) << back;
}

TEST(Png, LabelRoundTripExact) {
  test::TempDir dir;
  at::manual_seed(3);
  const at::Tensor labels = at::randint(0, 7, {9, 13}, at::kLong).to(at::kByte);
  io::write_label_png(dir / "m.png", labels);
  const at::Tensor back = io::read_label_png(dir / "m.png");
  EXPECT_EQ(back.scalar_type(), at::kByte);
  EXPECT_TRUE(at::equal(back, labels));
}

TEST(Png, LabelReaderRejectsRgbNamingFile) {
  test::TempDir dir;
  io::write_png(dir / "rgb.png", quantised_image(4, 4, 3, 1));
  EXPECT_DAMA_ERROR(io::read_label_png(dir / "rgb.png"), "rgb.png");
  EXPECT_DAMA_ERROR(io::read_label_png(dir / "rgb.png"), "3 channels");
}

TEST(Png, LabelWriterRejectsFloatNamingFile) {
  test::TempDir dir;
  EXPECT_DAMA_ERROR(io::write_label_png(dir / "f.png", at::zeros({4, 4})), "f.png");
  EXPECT_FALSE(fs::exists(dir / "f.png"));
}

TEST(Png, WriterRejectsBadShapesNamingFile) {
  test::TempDir dir;
  EXPECT_DAMA_ERROR(io::write_png(dir / "five.png", at::zeros({4, 4, 5})), "five.png");
  EXPECT_DAMA_ERROR(io::write_png(dir / "flat.png", at::zeros({16})), "flat.png");
  EXPECT_DAMA_ERROR(io::write_png(dir / "int.png", at::zeros({2, 2, 3}, at::kInt)), "int.png");
}

TEST(Png, ReadsIndependentEncoderOutput8And16Bit) {
  test::TempDir dir;
  const std::string script = std::string(kPythonPng) + "d = " + py_path(dir.path()) + R"PY(
w, h = 5, 3
png(d + '/rgb8.png', w, h, 8, 2, [bytes((x * 50 + y * 7 + c * 3) % 256 for x in range(w) for c in range(3)) for y in range(h)])
png(d + '/grey16.png', w, h, 16, 0, [b''.join(struct.pack('>H', x * 10000 + y * 111) for x in range(w)) for y in range(h)])
png(d + '/palette.png', w, h, 8, 3, [bytes(x % 2 for x in range(w)) for y in range(h)], palette=b'\x00\x00\x00\xff\x00\x00')
print('ok')
)PY";
  std::string out;
  ASSERT_EQ(test::run_python(script, &out), 0) << out;

  const at::Tensor rgb = io::read_image(dir / "rgb8.png");
  ASSERT_EQ(rgb.sizes(), (at::IntArrayRef{3, 5, 3}));
  for (int y = 0; y < 3; ++y) {
    for (int x = 0; x < 5; ++x) {
      for (int c = 0; c < 3; ++c) {
        EXPECT_FLOAT_EQ(rgb[y][x][c].item<float>() * 255.0f, float((x * 50 + y * 7 + c * 3) % 256));
      }
    }
  }
  const at::Tensor grey = io::read_image(dir / "grey16.png");
  ASSERT_EQ(grey.sizes(), (at::IntArrayRef{3, 5, 1}));
  EXPECT_NEAR(grey[2][4][0].item<float>(), (4 * 10000 + 2 * 111) / 65535.0, 1e-6);
  EXPECT_TRUE(io::read_image_info(dir / "grey16.png").is_16_bit);
  EXPECT_DAMA_ERROR(io::read_label_png(dir / "grey16.png"), "16-bit");
  EXPECT_DAMA_ERROR(io::read_label_png(dir / "palette.png"), "palette.png");
}

TEST(Jpeg, RoundTripApproximate) {
  test::TempDir dir;
  // A smooth gradient survives JPEG compression closely.
  const at::Tensor ramp = at::linspace(0, 1, 32).view({1, 32, 1}).expand({24, 32, 3}).contiguous();
  io::write_jpeg(dir / "r.jpg", ramp, 95);
  const at::Tensor back = io::read_image(dir / "r.jpg");
  ASSERT_EQ(back.sizes(), ramp.sizes());
  EXPECT_LT((back - ramp).abs().max().item<float>(), 0.05f);
  EXPECT_DAMA_ERROR(io::write_jpeg(dir / "a.jpg", at::zeros({2, 2, 4})), "a.jpg");
  const io::ImageInfo info = io::read_image_info(dir / "r.jpg");
  EXPECT_EQ(info.width, 32);
  EXPECT_EQ(info.height, 24);
  EXPECT_EQ(info.channels, 3);
  EXPECT_DAMA_ERROR(io::read_label_png(dir / "r.jpg"), "is a JPEG");  // lossy: no label mask
}

// Found by fuzzing: stb decodes a truncated JPEG from what is there, for seconds when a few
// hundred bytes declare thousands of pixels a side. A JPEG needs a bit per 8 x 8 block at least.
TEST(Jpeg, ATruncatedJpegIsRefusedAUniformOneIsNot) {
  test::TempDir dir;
  io::write_jpeg(dir / "white.jpg", at::ones({1024, 1024, 3}), 10);  // the most compressible
  EXPECT_EQ(io::read_image(dir / "white.jpg").size(0), 1024);
  const std::string bytes = read_file(dir / "white.jpg");
  test::write_bytes(dir / "cut.jpg", bytes.substr(0, 1024 * 1024 / 512 - 1));
  EXPECT_DAMA_ERROR(io::read_image(dir / "cut.jpg"), "cut.jpg");
  EXPECT_DAMA_ERROR(io::read_image(dir / "cut.jpg"), "is truncated");
  // Cut after a tenth of the data that a uniform image needs: libjpeg's warning is an error.
  test::write_bytes(dir / "end.jpg", bytes.substr(0, bytes.size() - bytes.size() / 10));
  EXPECT_DAMA_ERROR(io::read_image(dir / "end.jpg"), "cannot decode JPEG");
}

TEST(ImageCorrupt, MissingEmptyGarbageTruncatedNamed) {
  test::TempDir dir;
  EXPECT_DAMA_ERROR(io::read_image(dir / "none.png"), "none.png");
  EXPECT_DAMA_ERROR(io::read_image_info(dir / "none.png"), "none.png");
  test::write_bytes(dir / "empty.png", "");
  EXPECT_DAMA_ERROR(io::read_image(dir / "empty.png"), "empty.png");
  test::write_bytes(dir / "garbage.png", std::string(200, 'x'));
  EXPECT_DAMA_ERROR(io::read_image(dir / "garbage.png"), "garbage.png");
  EXPECT_DAMA_ERROR(io::read_image_info(dir / "garbage.png"), "garbage.png");
  EXPECT_DAMA_ERROR(io::read_label_png(dir / "garbage.png"), "garbage.png");

  io::write_png(dir / "ok.png", quantised_image(64, 64, 3, 9));
  const std::string bytes = read_file(dir / "ok.png");
  test::write_bytes(dir / "cut.png", bytes.substr(0, bytes.size() / 2));
  EXPECT_DAMA_ERROR(io::read_image(dir / "cut.png"), "cut.png");
  // The header alone is intact: the size is still readable without decoding.
  EXPECT_EQ(io::read_image_info(dir / "cut.png").width, 64);

  // Found by fuzzing: a chunk length larger than the file was allocated by stb before reading.
  std::string lying = bytes;
  lying.replace(lying.find("IDAT") - 4, 4, std::string("\x55\x00\x00\x00", 4));
  test::write_bytes(dir / "lying.png", lying);
  EXPECT_DAMA_ERROR(io::read_image(dir / "lying.png"), "lying.png");
  EXPECT_DAMA_ERROR(io::read_image(dir / "lying.png"), "more than the file holds");
  EXPECT_DAMA_ERROR(io::read_label_png(dir / "lying.png"), "more than the file holds");
  // … also when the file ends 11 bytes after the chunk's start (length and type, no CRC).
  test::write_bytes(dir / "short.png", lying.substr(0, lying.find("IDAT") + 7));
  EXPECT_DAMA_ERROR(io::read_image(dir / "short.png"), "more than the file holds");
  // Whatever follows IEND is not read.
  test::write_bytes(dir / "tail.png", bytes + std::string("\xff\xff\xff\xff junk", 9));
  EXPECT_EQ(io::read_image(dir / "tail.png").size(0), 64);
  // A small file whose header declares 40000 x 40000 pixels is refused before decoding.
  std::string huge = bytes;
  const std::size_t ihdr = huge.find("IHDR") + 4;
  huge.replace(ihdr, 8, std::string("\x00\x00\x9c\x40\x00\x00\x9c\x40", 8));
  test::write_bytes(dir / "huge.png", huge);
  EXPECT_DAMA_ERROR(io::read_image(dir / "huge.png"), "too large");
  // Found by fuzzing: bytes of no known format were taken for a TGA (it has no signature) and
  // decoded for seconds into a 2080 x 6188 image of zeros.
  test::write_bytes(dir / "tga.png", std::string("\xff\x00\x0a\x0a\x0a\x0a\x4a\x0a\x0a\x0a\x0a\x0a"
                                                 "\xff\xc0\x00\x11\x08\x20\x18\x2c\x18\x03",
                                                 22));
  EXPECT_DAMA_ERROR(io::read_image(dir / "tga.png"), "not of any known type");
  EXPECT_DAMA_ERROR(io::read_image_info(dir / "tga.png"), "not of any known type");
  EXPECT_DAMA_ERROR(io::read_label_png(dir / "tga.png"), "not of any known type");

  io::write_label_png(dir / "m.png", at::zeros({64, 64}, at::kByte));
  const std::string mask = read_file(dir / "m.png");
  test::write_bytes(dir / "mcut.png", mask.substr(0, mask.size() - 20));
  EXPECT_DAMA_ERROR(io::read_label_png(dir / "mcut.png"), "mcut.png");
}
