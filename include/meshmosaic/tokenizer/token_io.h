// Token files: whitespace-separated decimal ids, one stream per file (the golden files hold one
// line with a trailing newline).
#pragma once

#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/tokenizer/vocab.h"

namespace mm {

// Parses optionally signed decimal integers separated by whitespace. Values beyond int32 are
// saturated (they stay out of the vocabulary either way). Error (bad_input), naming `source`:
// anything that is not an integer, with its position.
Result<std::vector<Token>> parse_tokens(std::string_view text, const std::string& source);

// Error (bad_input): unreadable file, or what parse_tokens rejects.
Result<std::vector<Token>> read_tokens(const std::string& path);

// "t0 t1 ... tn\n" (just "\n" for no tokens).
std::string format_tokens(std::span<const Token> tokens);

// format_tokens() written atomically (core/atomic_file.h): no partial output on failure.
// Errors: bad_input when the directory does not exist (check_output_file), internal for a failed write.
Status write_tokens(const std::string& path, std::span<const Token> tokens);

}  // namespace mm
