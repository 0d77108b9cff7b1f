// Object File Format: "OFF" (optionally with counts on the same line), vertex and face counts,
// vertices, then faces as "n i0 i1 ...". Colour and other trailing values are ignored.
#include <string>

#include "io_common.h"

namespace mm::mesh_io {

namespace {

// Whitespace-separated words across lines, skipping '#' comments.
class WordReader {
 public:
  explicit WordReader(std::string_view text) : cursor_(text) {}
  bool next(std::string_view& word) {
    while (true) {
      while (pos_ < line_.size() && is_space(line_[pos_])) ++pos_;
      if (pos_ < line_.size() && line_[pos_] != '#') {
        const size_t start = pos_;
        while (pos_ < line_.size() && !is_space(line_[pos_])) ++pos_;
        word = line_.substr(start, pos_ - start);
        return true;
      }
      if (!cursor_.next_line(line_)) return false;
      pos_ = 0;
    }
  }
  // Skips the rest of the current line (trailing colour values of a face).
  void skip_line() { pos_ = line_.size(); }
  size_t line() const { return cursor_.line(); }

 private:
  TextCursor cursor_;
  std::string_view line_;
  size_t pos_ = 0;
};

}  // namespace

Status read_off(const std::string& path, std::string_view text, Mesh& mesh, const ReadOptions& options) {
  WordReader words(text);
  std::string_view word;
  if (!words.next(word) || word.size() < 3 || word.substr(word.size() - 3) != "OFF")
    return input_error(path + ": not an OFF file (missing OFF header)");
  int64_t counts[3] = {0, 0, 0};
  std::string_view count_words[3];
  for (int k = 0; k < 3; ++k) {
    if (!words.next(count_words[k]) || !parse_int64(count_words[k], counts[k]) || counts[k] < 0)
      return input_error(path + ": malformed OFF counts");
  }
  // Every vertex takes at least 6 bytes of text and every face 8: refuse counts the file cannot hold.
  const uint64_t n_vertices = static_cast<uint64_t>(counts[0]), n_faces = static_cast<uint64_t>(counts[1]);
  if (n_vertices > options.max_elements || n_faces > options.max_elements ||
      n_vertices * 6 + n_faces * 8 > text.size())
    return input_error(path + ": OFF header claims " + std::to_string(n_vertices) + " vertices and " +
                       std::to_string(n_faces) + " faces, more than the file holds");
  mesh.vertices.reserve(n_vertices);
  for (uint64_t i = 0; i < n_vertices; ++i) {
    Vec3 p;
    for (int a = 0; a < 3; ++a) {
      if (!words.next(word)) return input_error(path + ": truncated OFF file (vertex " + std::to_string(i) + ")");
      if (!parse_double(word, p[a]))
        return input_error(path + ": line " + std::to_string(words.line()) + ": malformed vertex: " +
                           number_problem(word));
    }
    mesh.vertices.push_back(p);
    words.skip_line();
  }
  std::vector<int32_t> corners;
  for (uint64_t f = 0; f < n_faces; ++f) {
    int64_t n;
    if (!words.next(word)) return input_error(path + ": truncated OFF file (face " + std::to_string(f) + ")");
    if (!parse_int64(word, n) || n < 3 || n > 1 << 20)
      return input_error(path + ": line " + std::to_string(words.line()) + ": bad face corner count");
    corners.clear();
    for (int64_t c = 0; c < n; ++c) {
      int64_t index;
      if (!words.next(word)) return input_error(path + ": truncated OFF file (face " + std::to_string(f) + ")");
      if (!parse_int64(word, index) || index < 0 || index > INT32_MAX)
        return input_error(path + ": line " + std::to_string(words.line()) + ": bad face index '" +
                           printable(word) + "'");
      corners.push_back(static_cast<int32_t>(index));
    }
    append_fan(corners.data(), corners.size(), mesh.faces);
    words.skip_line();
  }
  return {};
}

std::string write_off(const Mesh& mesh) {
  std::string out = "OFF\n" + std::to_string(mesh.vertices.size()) + " " + std::to_string(mesh.faces.size()) + " 0\n";
  for (const Vec3& v : mesh.vertices) {
    append_number(out, v[0]);
    out += ' ';
    append_number(out, v[1]);
    out += ' ';
    append_number(out, v[2]);
    out += '\n';
  }
  for (const Face& f : mesh.faces) {
    out += '3';
    for (int32_t idx : f) (out += ' ') += std::to_string(idx);
    out += '\n';
  }
  return out;
}

}  // namespace mm::mesh_io
