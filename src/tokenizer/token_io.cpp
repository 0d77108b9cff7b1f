#include "meshmosaic/tokenizer/token_io.h"

#include <charconv>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <system_error>

#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/core/printable.h"

namespace mm {
namespace {

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v'; }

}  // namespace

Result<std::vector<Token>> parse_tokens(std::string_view text, const std::string& source) {
  std::vector<Token> tokens;
  size_t i = 0, line = 1;
  const size_t n = text.size();
  while (i < n) {
    if (is_space(text[i])) {
      if (text[i] == '\n') ++line;
      ++i;
      continue;
    }
    size_t j = i;
    while (j < n && !is_space(text[j])) ++j;
    const std::string_view word = text.substr(i, j - i);
    std::string_view digits = word;
    bool negative = false;
    if (!digits.empty() && (digits[0] == '+' || digits[0] == '-')) {
      negative = digits[0] == '-';
      digits.remove_prefix(1);
    }
    bool ok = !digits.empty();
    for (char c : digits) ok = ok && c >= '0' && c <= '9';
    if (!ok) {
      const std::string shown = printable(word, 32);
      return input_error(source + ": line " + std::to_string(line) + ": token " +
                         std::to_string(tokens.size()) + " is not an integer: '" + shown + "'");
    }
    int64_t value = 0;
    const auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), value);
    (void)ptr;
    if (ec == std::errc::result_out_of_range || value > std::numeric_limits<Token>::max()) {
      value = negative ? std::numeric_limits<Token>::min() : std::numeric_limits<Token>::max();
    } else if (negative) {
      value = -value;
      if (value < std::numeric_limits<Token>::min()) value = std::numeric_limits<Token>::min();
    }
    tokens.push_back(static_cast<Token>(value));
    i = j;
  }
  return tokens;
}

Result<std::vector<Token>> read_tokens(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return input_error(path + ": is a directory");
  std::ifstream in(path, std::ios::binary);
  if (!in) return input_error(path + ": cannot open token file");
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) return input_error(path + ": read error");
  return parse_tokens(buffer.str(), path);
}

std::string format_tokens(std::span<const Token> tokens) {
  std::string s;
  s.reserve(tokens.size() * 5 + 1);
  char buf[16];
  for (size_t i = 0; i < tokens.size(); ++i) {
    if (i) s.push_back(' ');
    const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), tokens[i]);
    (void)ec;
    s.append(buf, end);
  }
  s.push_back('\n');
  return s;
}

Status write_tokens(const std::string& path, std::span<const Token> tokens) {
  return write_file_atomically(path, format_tokens(tokens));
}

}  // namespace mm
