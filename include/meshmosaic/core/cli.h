// Shared by the apps: the one-line error format and the exit codes.
#pragma once

#include <string_view>

#include "meshmosaic/core/status.h"

namespace mm {

// Prints "<tool>: error: <message>" on stderr and returns the status's exit code.
int report_error(std::string_view tool, const Status& status);

// The version string printed by every app's --version.
const char* version_string();

}  // namespace mm
