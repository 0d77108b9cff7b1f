#include "meshmosaic/tokenizer/token_io.h"

#include <charconv>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <system_error>

#include <unistd.h>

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
      std::string shown(word.substr(0, 32));
      for (char& c : shown) {
        if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
      }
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
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path target(path);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  if (!fs::is_directory(dir, ec)) return input_error(path + ": directory does not exist");
  if (fs::is_directory(target, ec)) return input_error(path + ": is a directory");
  const std::string tmp = path + ".tmp-" + std::to_string(static_cast<unsigned long>(::getpid()));
  const std::string text = format_tokens(tokens);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return input_error(path + ": cannot write (permission denied?)");
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    out.close();
    if (!out) {
      fs::remove(tmp, ec);
      return internal_error(path + ": write failed");
    }
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    return internal_error(path + ": cannot move the written file into place");
  }
  return Status::ok_status();
}

}  // namespace mm
