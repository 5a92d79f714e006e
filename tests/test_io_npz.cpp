// .npy/.npz: round trips, interop with real numpy in both directions, corrupt inputs.
#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <fstream>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/io/npz.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace dama;
using dama::io::Npz;

namespace {

// 0..23 as a (2,3,4) tensor of `type`.
at::Tensor base(at::ScalarType type) {
  return at::arange(24, at::kLong).reshape({2, 3, 4}).to(type);
}

Npz sample_npz() {
  Npz npz;
  npz.arrays["f4"] = base(at::kFloat) * 0.5;
  npz.arrays["f8"] = base(at::kDouble) * 0.25 - 3;
  npz.arrays["i4"] = base(at::kInt) - 12;
  npz.arrays["i8"] = base(at::kLong) * static_cast<int64_t>(1000000000) - 5;
  npz.arrays["u1"] = (base(at::kLong) * 10).to(at::kByte);
  npz.arrays["b1"] = base(at::kLong).remainder(3).eq(0);
  npz.arrays["i1"] = (base(at::kLong) - 12).to(at::kChar);
  npz.arrays["i2"] = (base(at::kLong) * -1000).to(at::kShort);
  npz.arrays["scalar"] = at::scalar_tensor(2.5, at::kDouble);
  npz.arrays["empty"] = at::zeros({0, 3}, at::kFloat);
  npz.arrays["strided"] = base(at::kFloat).transpose(0, 2);  // non-contiguous input
  npz.strings["gender"] = "female";
  npz.strings["unicode"] = "r\xc3\xa9sum\xc3\xa9 \xe2\x9c\x93";  // "résumé ✓"
  return npz;
}

void expect_same(const at::Tensor& got, const at::Tensor& want, const std::string& key) {
  ASSERT_TRUE(got.defined()) << key;
  EXPECT_EQ(got.scalar_type(), want.scalar_type()) << key;
  EXPECT_EQ(got.sizes(), want.sizes()) << key;
  EXPECT_TRUE(got.is_contiguous()) << key;
  EXPECT_TRUE(at::equal(got, want.contiguous())) << key;
}

std::string bytes_of(const fs::path& p) {
  return read_file(p);
}

std::string py_path(const fs::path& p) {
  return "r'" + p.string() + "'";
}

}  // namespace

TEST(Npz, RoundTripStoredAndDeflated) {
  test::TempDir dir;
  const Npz npz = sample_npz();
  for (bool compress : {false, true}) {
    const fs::path p = dir / (compress ? "c.npz" : "s.npz");
    io::write_npz(p, npz, compress);
    const Npz back = io::read_npz(p);
    EXPECT_EQ(back.source, p.string());
    ASSERT_EQ(back.arrays.size(), npz.arrays.size());
    for (const auto& [key, want] : npz.arrays) expect_same(back.get(key), want, key);
    EXPECT_EQ(back.strings, npz.strings);
    EXPECT_TRUE(back.skipped.empty());
  }
  // Deflate must actually compress this repetitive data.
  EXPECT_LT(fs::file_size(dir / "c.npz"), fs::file_size(dir / "s.npz"));
}

TEST(Npz, EmptyArchiveRoundTrips) {
  test::TempDir dir;
  io::write_npz(dir / "empty.npz", Npz{});
  const Npz back = io::read_npz(dir / "empty.npz");
  EXPECT_TRUE(back.arrays.empty());
  EXPECT_TRUE(back.strings.empty());
  std::string out;
  ASSERT_EQ(test::run_python("import numpy as np\nprint(len(np.load(" + py_path(dir / "empty.npz") +
                                 ").files))\n",
                             &out),
            0)
      << out;
  EXPECT_EQ(out, "0\n");
}

TEST(Npy, RoundTripAndHeaderAlignment) {
  test::TempDir dir;
  const Npz npz = sample_npz();
  for (const auto& [key, want] : npz.arrays) {
    const fs::path p = dir / (key + ".npy");
    io::write_npy(p, want);
    expect_same(io::read_npy(p), want, key);
    const std::string bytes = bytes_of(p);
    ASSERT_GT(bytes.size(), 10u);
    EXPECT_EQ(bytes.substr(0, 6), "\x93NUMPY");
    EXPECT_EQ(bytes[6], 1) << "npy version 1.0 expected";
    EXPECT_EQ(bytes[7], 0);
    const std::size_t header_len =
        static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
    EXPECT_EQ((10 + header_len) % 64, 0u) << key;
    EXPECT_EQ(bytes[10 + header_len - 1], '\n') << key;
    const io::NpyInfo info = io::inspect_npy(p);
    EXPECT_EQ(info.shape, std::vector<std::int64_t>(want.sizes().begin(), want.sizes().end()));
  }
}

TEST(Npz, GetMissingKeyNamesFile) {
  test::TempDir dir;
  io::write_npz(dir / "a.npz", sample_npz());
  const Npz npz = io::read_npz(dir / "a.npz");
  EXPECT_TRUE(npz.has("f4"));
  EXPECT_FALSE(npz.has("gender"));  // strings are not arrays
  EXPECT_DAMA_ERROR(npz.get("betas"), "a.npz");
  EXPECT_DAMA_ERROR(npz.get("betas"), "missing array 'betas'");
}

TEST(Npz, UnsupportedDtypeOnWriteNamesFile) {
  test::TempDir dir;
  Npz npz;
  npz.arrays["c"] = at::zeros({2}, at::kComplexFloat);
  EXPECT_DAMA_ERROR(io::write_npz(dir / "bad.npz", npz), "bad.npz");
  EXPECT_FALSE(fs::exists(dir / "bad.npz"));
}

// Files written by numpy's savez / savez_compressed / save, for every dtype dama reads.
class NumpyFixtures : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir("dama_npz_numpy");
    const std::string script = R"PY(
import numpy as np, os, zipfile, io
d = )PY" + py_path(dir_->path()) +
                               R"PY(
base = np.arange(24).reshape(2, 3, 4)
arrays = {
    'f4': (base * 0.5).astype('<f4'),
    'f8': (base * 0.25 - 3).astype('<f8'),
    'i4': (base - 12).astype('<i4'),
    'i8': (base * 1000000000 - 5).astype('<i8'),
    'u1': (base * 10).astype('u1'),
    'u4': base.astype('<u4') * np.uint32(180000000),
    'b1': base % 3 == 0,
    'fortran_f8': np.asfortranarray(base.astype('<f8')),
    'fortran_i4': np.asfortranarray((base - 12).astype('<i4')),
    'fortran_2d': np.asfortranarray(base.reshape(4, 6).astype('<f4')),
    'scalar': np.array(2.5, dtype='<f8'),
    'empty': np.zeros((0, 3), dtype='<f4'),
    'big_f4': (base * 0.5).astype('>f4'),
    'big_i8': (base - 12).astype('>i8'),
    'gender': np.array('female'),
    'bytes': np.array(b'neutral'),
}
assert arrays['fortran_f8'].flags.f_contiguous and not arrays['fortran_f8'].flags.c_contiguous
np.savez(os.path.join(d, 'plain.npz'), **arrays)
np.savez_compressed(os.path.join(d, 'compressed.npz'), **arrays)
np.save(os.path.join(d, 'fortran.npy'), arrays['fortran_f8'])
np.save(os.path.join(d, 'big.npy'), arrays['big_i8'])
np.savez(os.path.join(d, 'object.npz'), ok=np.arange(3),
         obj=np.array([{'a': 1}, None], dtype=object))

# Streamed archive (non-seekable output): data descriptors, Zip64 extras holding zeros.
class Stream(io.RawIOBase):
    def __init__(self): self.buf = bytearray()
    def writable(self): return True
    def write(self, b): self.buf += b; return len(b)
    def seekable(self): return False
    def tell(self): raise OSError('not seekable')
s = Stream()
np.savez(s, **arrays)
open(os.path.join(d, 'streamed.npz'), 'wb').write(bytes(s.buf))

# Zip64 local headers with sizes 0xFFFFFFFF and the real sizes only in the 0x0001 extra field.
raw = bytearray(open(os.path.join(d, 'plain.npz'), 'rb').read())
zip64_locals = 0
for info in zipfile.ZipFile(os.path.join(d, 'plain.npz')).infolist():
    o = info.header_offset
    name_len, extra_len = int.from_bytes(raw[o+26:o+28], 'little'), int.from_bytes(raw[o+28:o+30], 'little')
    extra = raw[o+30+name_len:o+30+name_len+extra_len]
    if extra[:2] == b'\x01\x00':
        zip64_locals += 1
        raw[o+18:o+26] = b'\xff' * 8
open(os.path.join(d, 'zip64_ffff.npz'), 'wb').write(bytes(raw))
assert np.load(os.path.join(d, 'zip64_ffff.npz'))['f4'].sum() == arrays['f4'].sum()
print('zip64 local headers:', zip64_locals, 'of', len(arrays))
)PY";
    std::string out;
    status_ = test::run_python(script, &out);
    output_ = new std::string(out);
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete output_;
  }
  void SetUp() override { ASSERT_EQ(status_, 0) << *output_; }

  static fs::path path(const std::string& name) { return dir_->path() / name; }

  // Checks every array of the fixture against the formulas used to create it.
  static void check_fixture(const Npz& npz) {
    const at::Tensor b = base(at::kLong);
    expect_same(npz.get("f4"), base(at::kFloat) * 0.5, "f4");
    expect_same(npz.get("f8"), base(at::kDouble) * 0.25 - 3, "f8");
    expect_same(npz.get("i4"), base(at::kInt) - 12, "i4");
    expect_same(npz.get("i8"), b * static_cast<int64_t>(1000000000) - 5, "i8");
    expect_same(npz.get("u1"), (b * 10).to(at::kByte), "u1");
    expect_same(npz.get("u4"), b * static_cast<int64_t>(180000000),
                "u4");  // widened to int64, above INT32_MAX
    expect_same(npz.get("b1"), b.remainder(3).eq(0), "b1");
    expect_same(npz.get("fortran_f8"), base(at::kDouble), "fortran_f8");
    expect_same(npz.get("fortran_i4"), base(at::kInt) - 12, "fortran_i4");
    expect_same(npz.get("fortran_2d"), base(at::kFloat).reshape({4, 6}), "fortran_2d");
    expect_same(npz.get("scalar"), at::scalar_tensor(2.5, at::kDouble), "scalar");
    expect_same(npz.get("empty"), at::zeros({0, 3}, at::kFloat), "empty");
    expect_same(npz.get("big_f4"), base(at::kFloat) * 0.5, "big_f4");
    expect_same(npz.get("big_i8"), b - 12, "big_i8");
    EXPECT_EQ(npz.strings.at("gender"), "female");
    EXPECT_EQ(npz.strings.at("bytes"), "neutral");
    EXPECT_EQ(npz.arrays.size(), 14u);
  }

  static test::TempDir* dir_;
  static int status_;
  static std::string* output_;
};
test::TempDir* NumpyFixtures::dir_ = nullptr;
int NumpyFixtures::status_ = -1;
std::string* NumpyFixtures::output_ = nullptr;

TEST_F(NumpyFixtures, ReadsSavez) {
  check_fixture(io::read_npz(path("plain.npz")));
}
TEST_F(NumpyFixtures, ReadsSavezCompressed) {
  check_fixture(io::read_npz(path("compressed.npz")));
}
TEST_F(NumpyFixtures, ReadsStreamedArchive) {
  check_fixture(io::read_npz(path("streamed.npz")));
}

TEST_F(NumpyFixtures, ReadsZip64LocalHeaders) {
  // numpy's own files carry Zip64 extras in their local headers; the second file also has
  // the 0xFFFFFFFF size markers.
  EXPECT_NE(output_->find("zip64 local headers: 16 of 16"), std::string::npos) << *output_;
  check_fixture(io::read_npz(path("zip64_ffff.npz")));
}

TEST_F(NumpyFixtures, ReadsNpyFortranAndBigEndian) {
  expect_same(io::read_npy(path("fortran.npy")), base(at::kDouble), "fortran.npy");
  expect_same(io::read_npy(path("big.npy")), base(at::kLong) - 12, "big.npy");
  const io::NpyInfo info = io::inspect_npy(path("fortran.npy"));
  EXPECT_TRUE(info.fortran_order);
  EXPECT_EQ(info.descr, "<f8");
}

TEST_F(NumpyFixtures, InspectListsHeaders) {
  const auto infos = io::inspect_npz(path("compressed.npz"));
  ASSERT_EQ(infos.size(), 16u);
  bool saw_gender = false;
  for (const auto& info : infos) {
    if (info.key == "gender") {
      saw_gender = true;
      EXPECT_EQ(info.descr, "<U6");
      EXPECT_TRUE(info.shape.empty());
    }
    if (info.key == "u4") {
      EXPECT_EQ(io::shape_string(info.shape), "(2, 3, 4)");
    }
  }
  EXPECT_TRUE(saw_gender);
}

TEST_F(NumpyFixtures, ObjectArrayRejectedNamingFileAndKey) {
  EXPECT_DAMA_ERROR(io::read_npz(path("object.npz")), "object.npz");
  EXPECT_DAMA_ERROR(io::read_npz(path("object.npz")), "'obj'");
  io::NpzReadOptions opts;
  opts.skip_object_arrays = true;
  const Npz npz = io::read_npz(path("object.npz"), opts);
  EXPECT_EQ(npz.skipped, std::vector<std::string>{"obj"});
  expect_same(npz.get("ok"), at::arange(3, at::kLong), "ok");
}

TEST(NumpyLoadsOurs, EveryDtypeStoredDeflatedAndNpy) {
  test::TempDir dir;
  const Npz npz = sample_npz();
  io::write_npz(dir / "s.npz", npz, false);
  io::write_npz(dir / "c.npz", npz, true);
  io::write_npy(dir / "f8.npy", npz.arrays.at("f8"));
  const std::string script = R"PY(
import numpy as np, zipfile
d = )PY" + py_path(dir.path()) +
                             R"PY(
base = np.arange(24).reshape(2, 3, 4)
want = {
    'f4': (base * 0.5).astype('<f4'), 'f8': (base * 0.25 - 3).astype('<f8'),
    'i4': (base - 12).astype('<i4'), 'i8': (base * 1000000000 - 5).astype('<i8'),
    'u1': (base * 10).astype('u1'), 'b1': base % 3 == 0, 'i1': (base - 12).astype('i1'),
    'i2': (base * -1000).astype('<i2'), 'scalar': np.array(2.5),
    'empty': np.zeros((0, 3), dtype='<f4'),
    'strided': np.ascontiguousarray((base.astype('<f4')).transpose(2, 1, 0)),
}
for name, method in (('s.npz', zipfile.ZIP_STORED), ('c.npz', zipfile.ZIP_DEFLATED)):
    z = np.load(d + '/' + name)
    assert sorted(z.files) == sorted(list(want) + ['gender', 'unicode']), z.files
    for k, v in want.items():
        assert z[k].dtype == v.dtype, (name, k, z[k].dtype, v.dtype)
        assert z[k].shape == v.shape, (name, k)
        assert np.array_equal(z[k], v), (name, k)
    assert z['gender'][()] == 'female' and z['gender'].shape == ()
    assert z['unicode'][()] == 'r\u00e9sum\u00e9 \u2713', repr(z['unicode'][()])
    assert all(i.compress_type == method for i in zipfile.ZipFile(d + '/' + name).infolist())
a = np.load(d + '/f8.npy')
assert a.dtype == np.float64 and np.array_equal(a, want['f8'])
with open(d + '/f8.npy', 'rb') as f:
    assert np.lib.format.read_magic(f) == (1, 0)
    np.lib.format.read_array_header_1_0(f)
    assert f.tell() % 64 == 0
print('OK')
)PY";
  std::string out;
  EXPECT_EQ(test::run_python(script, &out), 0) << out;
  EXPECT_EQ(out, "OK\n");
}

// ---- corrupt and truncated inputs ---------------------------------------------------------

TEST(NpzCorrupt, MissingFileNamed) {
  EXPECT_DAMA_ERROR(io::read_npz("/nonexistent/body.npz"), "/nonexistent/body.npz");
  EXPECT_DAMA_ERROR(io::read_npy("/nonexistent/a.npy"), "/nonexistent/a.npy");
}

TEST(NpzCorrupt, GarbageAndEmptyFilesNamed) {
  test::TempDir dir;
  test::write_bytes(dir / "garbage.npz", "this is not a zip archive at all, just some text....");
  EXPECT_DAMA_ERROR(io::read_npz(dir / "garbage.npz"), "garbage.npz");
  test::write_bytes(dir / "empty.npz", "");
  EXPECT_DAMA_ERROR(io::read_npz(dir / "empty.npz"), "empty.npz");
}

TEST(NpzCorrupt, TruncatedArchiveNamed) {
  test::TempDir dir;
  io::write_npz(dir / "full.npz", sample_npz(), true);
  const std::string bytes = bytes_of(dir / "full.npz");
  for (std::size_t keep : {bytes.size() / 2, bytes.size() - 30, std::size_t(40)}) {
    test::write_bytes(dir / "cut.npz", bytes.substr(0, keep));
    EXPECT_DAMA_ERROR(io::read_npz(dir / "cut.npz"), "cut.npz");
  }
}

TEST(NpzCorrupt, DamagedDeflateDataNamed) {
  test::TempDir dir;
  Npz npz;
  npz.arrays["betas"] = at::arange(4000, at::kFloat).sin();
  io::write_npz(dir / "ok.npz", npz, true);
  std::string bytes = bytes_of(dir / "ok.npz");
  // Damage the middle of the compressed member (not the zip directory at the end).
  for (std::size_t i = 200; i < 260; ++i) bytes[i] = static_cast<char>(bytes[i] ^ 0x5A);
  test::write_bytes(dir / "damaged.npz", bytes);
  EXPECT_DAMA_ERROR(io::read_npz(dir / "damaged.npz"), "damaged.npz");
  EXPECT_DAMA_ERROR(io::read_npz(dir / "damaged.npz"), "'betas'");
}

TEST(NpzCorrupt, DamagedStoredDataFailsCrcNamed) {
  test::TempDir dir;
  Npz npz;
  npz.arrays["betas"] = at::arange(100, at::kFloat);
  io::write_npz(dir / "ok.npz", npz, false);
  std::string bytes = bytes_of(dir / "ok.npz");
  bytes[200] = static_cast<char>(bytes[200] ^ 0x01);  // inside the array data
  test::write_bytes(dir / "flipped.npz", bytes);
  EXPECT_DAMA_ERROR(io::read_npz(dir / "flipped.npz"), "flipped.npz");
}

TEST(NpyCorrupt, TruncatedBadMagicAndBadHeaderNamed) {
  test::TempDir dir;
  io::write_npy(dir / "ok.npy", at::arange(50, at::kDouble));
  const std::string bytes = bytes_of(dir / "ok.npy");
  test::write_bytes(dir / "short.npy", bytes.substr(0, bytes.size() - 8));
  EXPECT_DAMA_ERROR(io::read_npy(dir / "short.npy"), "short.npy");
  EXPECT_DAMA_ERROR(io::read_npy(dir / "short.npy"), "truncated");
  test::write_bytes(dir / "header_cut.npy", bytes.substr(0, 30));
  EXPECT_DAMA_ERROR(io::read_npy(dir / "header_cut.npy"), "header_cut.npy");
  std::string magic = bytes;
  magic[1] = 'X';
  test::write_bytes(dir / "magic.npy", magic);
  EXPECT_DAMA_ERROR(io::read_npy(dir / "magic.npy"), "magic.npy");
  std::string header = bytes;
  header.replace(header.find("'shape'"), 7, "'shapE'");
  test::write_bytes(dir / "header.npy", header);
  EXPECT_DAMA_ERROR(io::read_npy(dir / "header.npy"), "header.npy");
  std::string dtype = bytes;
  dtype.replace(dtype.find("<f8"), 3, "<c8");
  test::write_bytes(dir / "complex.npy", dtype);
  EXPECT_DAMA_ERROR(io::read_npy(dir / "complex.npy"), "complex.npy");
  // Found by fuzzing: a version-2 header length of 60 MB in a short file was allocated first.
  const std::string long_header =
      std::string("\x93NUMPY\x02\x00", 8) + std::string("\x00\x00\x94\x03", 4) + bytes.substr(10);
  test::write_bytes(dir / "long_header.npy", long_header);
  EXPECT_DAMA_ERROR(io::read_npy(dir / "long_header.npy"), "truncated npy header");
  // Found by fuzzing: an item size of 48 digits overflowed std::stoi (std::out_of_range).
  std::string wide = bytes;
  wide.replace(wide.find("<f8"), 3, "<f" + std::string(48, '1'));
  test::write_bytes(dir / "wide.npy", wide);
  EXPECT_DAMA_ERROR(io::read_npy(dir / "wide.npy"), "item size too large");
  // Found by fuzzing: an empty shape whose other dimensions overflow int64 (libtorch's strides).
  std::string dict =
      "{'descr': '<f8', 'fortran_order': False, 'shape': (0,66001600,1001600,6600,100), }";
  dict += std::string(127 - (10 + dict.size()) % 64 - 63, ' ') + "\n";
  const std::string empty_huge = std::string("\x93NUMPY\x01\x00", 8) +
                                 static_cast<char>(dict.size() & 0xff) +
                                 static_cast<char>(dict.size() >> 8) + dict;
  test::write_bytes(dir / "empty_huge.npy", empty_huge);
  EXPECT_DAMA_ERROR(io::read_npy(dir / "empty_huge.npy"), "too large");
  std::string extra = bytes + "junk";
  test::write_bytes(dir / "extra.npy", extra);
  EXPECT_DAMA_ERROR(io::read_npy(dir / "extra.npy"), "extra.npy");
}

// A header declaring a huge shape is refused from the sizes alone, before any allocation
// (1e12 × 3 float32 would be 12 TB), in .npy files, in archives and when only inspecting.
TEST(NpyCorrupt, AbsurdShapeRefusedBeforeAllocating) {
  test::TempDir dir;
  io::write_npy(dir / "ok.npy", at::zeros({4, 3}, at::kFloat));
  std::string bytes = bytes_of(dir / "ok.npy");
  const std::size_t at_shape = bytes.find("(4, 3)");
  ASSERT_NE(at_shape, std::string::npos);
  bytes.replace(at_shape, 6, "(1000000000000, 3)");
  bytes.erase(bytes.find('\n', at_shape) - 12, 12);  // keep the header's padded length
  test::write_bytes(dir / "huge.npy", bytes);
  EXPECT_DAMA_ERROR(io::read_npy(dir / "huge.npy"), "more data than");
  EXPECT_DAMA_ERROR(io::inspect_npy(dir / "huge.npy"), "huge.npy");
  io::Npz npz;
  npz.arrays["big"] = at::zeros({4, 3}, at::kFloat);
  io::write_npz(dir / "ok.npz", npz, /*compress=*/false);
  std::string zip = bytes_of(dir / "ok.npz");
  const std::size_t in_zip = zip.find("(4, 3)");
  ASSERT_NE(in_zip, std::string::npos);
  zip.replace(in_zip, 6, "(9999999, 3)");
  zip.erase(zip.find('\n', in_zip) - 6, 6);
  test::write_bytes(dir / "huge.npz", zip);
  EXPECT_DAMA_ERROR(io::read_npz(dir / "huge.npz"), "more data than");
}
