#include "meshmosaic/core/cli.h"

#include <cstdio>
#include <string>

namespace mm {

int report_error(std::string_view tool, const Status& status) {
  std::string line = std::string(tool) + ": error: " + status.message();
  // One line, whatever the message holds.
  for (char& c : line) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  std::fprintf(stderr, "%s\n", line.c_str());
  return status.ok() ? static_cast<int>(ErrorCode::internal) : status.exit_code();
}

const char* version_string() { return MESHMOSAIC_VERSION; }

}  // namespace mm
