#include "dama/io/npz.h"

#include <zip.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <utility>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/io/npy_format.h"

namespace fs = std::filesystem;

namespace dama::io {
namespace {

std::string array_what(const std::string& key) {
  return "array '" + key + "'";
}

void require_regular_file(const fs::path& path) {
  std::error_code ec;
  require(fs::exists(path, ec), path.string(), "file not found");
  require(fs::is_regular_file(path, ec), path.string(), "not a regular file");
  require(fs::file_size(path, ec) > 0, path.string(), "empty file");
}

std::string zip_code_message(int code) {
  zip_error_t error;
  zip_error_init_with_code(&error, code);
  std::string message = zip_error_strerror(&error);
  zip_error_fini(&error);
  return message;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// An archive opened for reading; members are visited in archive order.
class ZipArchive {
 public:
  explicit ZipArchive(const fs::path& path) : source_(path.string()) {
    require_regular_file(path);
    int code = 0;
    zip_ = zip_open(path.c_str(), ZIP_RDONLY, &code);
    if (!zip_) {
      throw Error(source_, "not a readable npz (zip) archive: " + zip_code_message(code));
    }
  }
  ~ZipArchive() { zip_discard(zip_); }
  ZipArchive(const ZipArchive&) = delete;
  ZipArchive& operator=(const ZipArchive&) = delete;

  // Calls visit(key, header, read) for every "<key>.npy" member, with `read` positioned just
  // after the header. Other members are skipped.
  template <typename Visit>
  void for_each_array(Visit&& visit) {
    const zip_int64_t count = zip_get_num_entries(zip_, 0);
    for (zip_int64_t i = 0; i < count; ++i) {
      zip_stat_t st;
      zip_stat_init(&st);
      if (zip_stat_index(zip_, i, 0, &st) != 0) {
        throw Error(source_,
                    "cannot read archive entry " + std::to_string(i) + ": " + zip_strerror(zip_));
      }
      const std::string name = st.name ? st.name : "";
      if (!ends_with(name, ".npy")) {
        log_verbose(source_, ": ignoring archive member '", name, "'");
        continue;
      }
      const std::string key = name.substr(0, name.size() - 4);
      zip_file_t* file = zip_fopen_index(zip_, i, 0);
      if (!file) {
        throw Error(source_, array_what(key) + ": cannot open member: " + zip_strerror(zip_));
      }
      struct Closer {
        zip_file_t* f;
        ~Closer() { zip_fclose(f); }
      } closer{file};
      const npy::ReadFn read = [&](void* dst, std::size_t n) -> std::size_t {
        const zip_int64_t got = zip_fread(file, dst, n);
        if (got < 0) {
          throw Error(source_, array_what(key) + ": corrupt member: " + zip_file_strerror(file));
        }
        return static_cast<std::size_t>(got);
      };
      const std::uint64_t size =
          (st.valid & ZIP_STAT_SIZE) ? static_cast<std::uint64_t>(st.size) : npy::kUnknownSize;
      const npy::Header header = npy::read_header(read, source_, array_what(key), size);
      visit(key, header, read);
    }
  }

  const std::string& source() const { return source_; }

 private:
  std::string source_;
  zip_t* zip_ = nullptr;
};

// Reading to the end also makes libzip verify the member's CRC.
void expect_end(const npy::ReadFn& read, const std::string& source, const std::string& what) {
  char extra = 0;
  if (read(&extra, 1) != 0) {
    throw Error(source, (what.empty() ? "" : what + ": ") + "unexpected data after the array");
  }
}

// The 22-byte end-of-central-directory record of an archive without members (libzip writes
// nothing at all for one).
std::string empty_zip() {
  std::string eocd = "PK\x05\x06";
  eocd.append(18, '\0');
  return eocd;
}

void write_zip(const fs::path& tmp, const std::string& source,
               const std::vector<std::pair<std::string, std::string>>& members, bool compress) {
  int code = 0;
  zip_t* zip = zip_open(tmp.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &code);
  if (!zip) throw Error(source, "cannot create zip archive: " + zip_code_message(code));
  auto fail = [&](const std::string& what) {
    const std::string message = what + ": " + zip_strerror(zip);
    zip_discard(zip);
    throw Error(source, message);
  };
  for (const auto& [name, bytes] : members) {
    zip_source_t* src = zip_source_buffer(zip, bytes.data(), bytes.size(), 0);
    if (!src) fail("cannot add '" + name + "'");
    const zip_int64_t index = zip_file_add(zip, name.c_str(), src, ZIP_FL_ENC_UTF_8);
    if (index < 0) {
      zip_source_free(src);
      fail("cannot add '" + name + "'");
    }
    // A fixed timestamp (1980-01-02, the zip epoch) keeps archives byte-identical across runs.
    if (zip_file_set_mtime(zip, static_cast<zip_uint64_t>(index), 315619200, 0) != 0) {
      fail("cannot set the time of '" + name + "'");
    }
    if (zip_set_file_compression(zip, index, compress ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0) != 0) {
      fail("cannot set compression of '" + name + "'");
    }
  }
  if (zip_close(zip) != 0) fail("cannot write zip archive");
}

}  // namespace

bool Npz::has(const std::string& key) const {
  return arrays.count(key) > 0;
}

const at::Tensor& Npz::get(const std::string& key) const {
  const auto it = arrays.find(key);
  if (it == arrays.end()) throw Error(source, "missing array '" + key + "'");
  return it->second;
}

Npz read_npz(const fs::path& path, const NpzReadOptions& opts) {
  ZipArchive archive(path);
  Npz npz;
  npz.source = archive.source();
  archive.for_each_array([&](const std::string& key, const npy::Header& header,
                             const npy::ReadFn& read) {
    if (header.kind == 'O') {
      if (!opts.skip_object_arrays) {
        throw Error(npz.source, array_what(key) + " is an object array (dtype '" + header.descr +
                                    "', pickled Python objects); dama "
                                    "cannot read it");
      }
      npz.skipped.push_back(key);
      return;
    }
    npy::Value value = npy::read_body(header, read, npz.source, array_what(key));
    expect_end(read, npz.source, array_what(key));
    if (value.is_string) {
      npz.strings[key] = std::move(value.text);
    } else {
      npz.arrays[key] = std::move(value.tensor);
    }
  });
  return npz;
}

void write_npz(const fs::path& path, const Npz& npz, bool compress) {
  const std::string source = path.string();
  std::vector<std::pair<std::string, std::string>> members;
  for (const auto& [key, array] : npz.arrays) {
    require(!key.empty(), source, "array with an empty key");
    members.emplace_back(key + ".npy", npy::encode_tensor(array, source + ": " + array_what(key)));
  }
  for (const auto& [key, text] : npz.strings) {
    require(!key.empty(), source, "string with an empty key");
    require(npz.arrays.count(key) == 0, source, "key '" + key + "' is both an array and a string");
    members.emplace_back(key + ".npy", npy::encode_string(text, source + ": string '" + key + "'"));
  }
  write_atomic(path, [&](const fs::path& tmp) {
    if (members.empty()) {
      std::ofstream(tmp, std::ios::binary) << empty_zip();
      return;
    }
    write_zip(tmp, source, members, compress);
  });
}

at::Tensor read_npy(const fs::path& path) {
  require_regular_file(path);
  const std::string source = path.string();
  std::ifstream in(path, std::ios::binary);
  require(in.good(), source, std::string("cannot open: ") + std::strerror(errno));
  const npy::ReadFn read = [&](void* dst, std::size_t n) -> std::size_t {
    in.read(static_cast<char*>(dst), static_cast<std::streamsize>(n));
    require(!in.bad(), source, "read failed");
    return static_cast<std::size_t>(in.gcount());
  };
  const npy::Header header = npy::read_header(read, source, "", fs::file_size(path));
  npy::Value value = npy::read_body(header, read, source, "");
  require(!value.is_string, source, "holds a string (dtype '" + header.descr + "'), not an array");
  expect_end(read, source, "");
  return value.tensor;
}

void write_npy(const fs::path& path, const at::Tensor& array) {
  write_file_atomic(path, npy::encode_tensor(array, path.string()));
}

std::vector<NpyInfo> inspect_npz(const fs::path& path) {
  ZipArchive archive(path);
  std::vector<NpyInfo> infos;
  archive.for_each_array([&](const std::string& key, const npy::Header& h, const npy::ReadFn&) {
    infos.push_back({key, h.descr, h.shape, h.fortran_order});
  });
  return infos;
}

NpyInfo inspect_npy(const fs::path& path) {
  require_regular_file(path);
  std::ifstream in(path, std::ios::binary);
  const npy::ReadFn read = [&](void* dst, std::size_t n) -> std::size_t {
    in.read(static_cast<char*>(dst), static_cast<std::streamsize>(n));
    return static_cast<std::size_t>(in.gcount());
  };
  const npy::Header h = npy::read_header(read, path.string(), "", fs::file_size(path));
  return {"", h.descr, h.shape, h.fortran_order};
}

std::string shape_string(const std::vector<std::int64_t>& shape) {
  return npy::shape_string(shape);
}

}  // namespace dama::io
