// Internal to src/mesh: helpers shared by the format readers and writers.
#pragma once

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "meshmosaic/core/printable.h"
#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/mesh.h"

namespace mm::mesh_io {

// Reads a whole file; errors name the path.
Result<std::string> read_file(const std::string& path);

// A cursor over text that never reads past the end.
class TextCursor {
 public:
  explicit TextCursor(std::string_view text) : text_(text) {}

  bool at_end() const { return pos_ >= text_.size(); }
  size_t line() const { return line_; }

  // Next line without its terminator (handles \n, \r\n and \r); false at the end.
  bool next_line(std::string_view& out) {
    if (at_end()) return false;
    const size_t start = pos_;
    while (pos_ < text_.size() && text_[pos_] != '\n' && text_[pos_] != '\r') ++pos_;
    out = text_.substr(start, pos_ - start);
    if (pos_ < text_.size() && text_[pos_] == '\r') ++pos_;
    if (pos_ < text_.size() && text_[pos_] == '\n') ++pos_;
    ++line_;
    return true;
  }
  size_t offset() const { return pos_; }

 private:
  std::string_view text_;
  size_t pos_ = 0;
  size_t line_ = 0;
};

inline bool is_space(char c) { return c == ' ' || c == '\t' || c == '\v' || c == '\f'; }

// Splits a line into whitespace-separated words, at most `max_words` (the rest is dropped).
inline size_t split_words(std::string_view line, std::string_view* words, size_t max_words) {
  size_t n = 0, i = 0;
  while (i < line.size() && n < max_words) {
    while (i < line.size() && is_space(line[i])) ++i;
    if (i >= line.size()) break;
    const size_t start = i;
    while (i < line.size() && !is_space(line[i])) ++i;
    words[n++] = line.substr(start, i - start);
  }
  return n;
}

// A finite number: "nan" and "inf" are refused where they are read, never stored.
inline bool parse_double(std::string_view s, double& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && ptr == s.data() + s.size() && std::isfinite(out);
}

// Why parse_double refused `s`, for a message.
inline std::string number_problem(std::string_view s) {
  double v;
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec == std::errc() && ptr == s.data() + s.size()) return "NaN or infinite value '" + printable(s) + "'";
  return "malformed number '" + printable(s) + "'";
}

inline bool parse_int64(std::string_view s, int64_t& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && ptr == s.data() + s.size();
}

// Appends a polygon as a fan from its first corner: (c0, c1, c2), (c0, c2, c3), ...
inline void append_fan(const int32_t* corners, size_t n, std::vector<Face>& faces) {
  for (size_t k = 1; k + 1 < n; ++k) faces.push_back({corners[0], corners[k], corners[k + 1]});
}

// Checks coordinates and indices, welds exact duplicates when asked. Errors name `path`.
Status finish_mesh(const std::string& path, Mesh& mesh, const ReadOptions& options);

// Shortest text that reads back to the same double.
inline void append_number(std::string& out, double v) {
  char buf[32];
  const auto [ptr, ec] = std::to_chars(buf, buf + sizeof(buf), v);
  out.append(buf, ec == std::errc() ? ptr : buf);
}

// Format readers and writers (one per file format).
Status read_obj(const std::string& path, std::string_view text, Mesh& mesh, const ReadOptions& options);
// `normals`: when given, the vertex element's nx, ny, nz (if it has them) are read into it.
Status read_ply(const std::string& path, std::string_view data, Mesh& mesh, const ReadOptions& options,
                std::vector<Vec3>* normals = nullptr);
Status read_off(const std::string& path, std::string_view text, Mesh& mesh, const ReadOptions& options);
Status read_stl(const std::string& path, std::string_view data, Mesh& mesh, const ReadOptions& options);
Status read_drc(const std::string& path, std::string_view data, Mesh& mesh, const ReadOptions& options);
// `binary`: .glb, else .gltf JSON.
Status read_gltf(const std::string& path, std::string_view data, bool binary, Mesh& mesh, const ReadOptions& options);
// A Draco mesh (a .drc file or a glTF KHR_draco_mesh_compression buffer view) within the Draco
// budget for its size: positions from the attribute with `position_id` as unique id, or the one
// named POSITION when it is negative.
Status decode_draco(const std::string& path, std::string_view data, int position_id, Mesh& mesh,
                    const ReadOptions& options);

std::string write_obj(const Mesh& mesh);
std::string write_ply(const Mesh& mesh, const WriteOptions& options);
std::string write_off(const Mesh& mesh);
std::string write_stl(const Mesh& mesh, const WriteOptions& options);
Result<std::string> write_drc(const Mesh& mesh);
Result<std::string> write_gltf(const Mesh& mesh, bool binary, const WriteOptions& options);

template <class T>
inline void append_binary(std::string& out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out.append(bytes, sizeof(T));
}

}  // namespace mm::mesh_io
