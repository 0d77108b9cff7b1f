// Quoting bytes that come from an input file in a message. A message is one line on a terminal:
// a raw ESC would drive the terminal, a NUL would cut the message, a newline would split it.
// Every reader quotes file content through this one function.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace mm {

// `bytes` with printable ASCII (0x20-0x7e) kept and every other byte (control, DEL, non-ASCII)
// and the backslash written as \xNN; at most `max_bytes` input bytes, then "...".
//   printable("v\x1b[2J") == "v\\x1b[2J"
std::string printable(std::string_view bytes, size_t max_bytes = 64);

}  // namespace mm
