// Writing a small text file (a JSON report) so that no partial file is ever left behind.
// Internal to src/pipeline.
#pragma once

#include <cstdio>
#include <fstream>
#include <string>

#include "meshmosaic/core/status.h"

namespace mm {

// Writes "<path>.tmp", then renames it to `path`; on failure removes the temporary file.
inline Status write_text_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary);
    out << text;
    if (!out) {
      std::remove(tmp.c_str());
      return internal_error(path + ": write failed");
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return internal_error(path + ": cannot rename temporary file");
  }
  return {};
}

}  // namespace mm
