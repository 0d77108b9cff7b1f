// PNG encoding through libpng's simplified API, into memory and then to the file atomically.
#include <png.h>

#include <string>

#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/render/render.h"

namespace mm {

Status write_png(const std::string& path, const Image& image) {
  if (image.width < 1 || image.height < 1 ||
      image.rgb.size() != 3 * static_cast<size_t>(image.width) * static_cast<size_t>(image.height))
    return internal_error(path + ": the image's pixels do not fit its size");
  png_image png{};
  png.version = PNG_IMAGE_VERSION;
  png.width = static_cast<png_uint_32>(image.width);
  png.height = static_cast<png_uint_32>(image.height);
  png.format = PNG_FORMAT_RGB;
  png_alloc_size_t size = 0;
  // The first call only measures.
  if (!png_image_write_to_memory(&png, nullptr, &size, 0, image.rgb.data(), 0, nullptr))
    return internal_error(path + ": PNG encoding failed: " + png.message);
  std::string bytes(size, '\0');
  if (!png_image_write_to_memory(&png, bytes.data(), &size, 0, image.rgb.data(), 0, nullptr))
    return internal_error(path + ": PNG encoding failed: " + png.message);
  bytes.resize(size);
  return write_file_atomically(path, bytes);
}

}  // namespace mm
