// The image loader (stb): read_image_info, read_image and read_label_png on PNG and JPEG bytes.
#include "dama/io/image.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return dama::fuzz::read_as_file(data, size, "input.png", [](const auto& path) {
    dama::io::read_image_info(path);
    try {
      dama::io::read_label_png(path);
    } catch (const dama::Error&) {
    }
    dama::io::read_image(path);
  });
}
