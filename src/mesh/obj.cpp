// Wavefront OBJ: `v` (with its optional `r g b` colour) and `f` records; everything else (vt, vn,
// g, o, s, usemtl, mtllib, l, p) is skipped, which flattens groups and objects into one mesh.
#include <algorithm>
#include <string>

#include "io_common.h"

namespace mm::mesh_io {

namespace {

Status obj_error(const std::string& path, size_t line, const std::string& what) {
  return input_error(path + ": line " + std::to_string(line) + ": " + what);
}

}  // namespace

Status read_obj(const std::string& path, std::string_view text, Mesh& mesh, const ReadOptions& options) {
  TextCursor cursor(text);
  std::string_view line;
  std::string_view words[8];
  std::vector<int32_t> corners;
  size_t n_records = 0;
  bool colored = false;  // every vertex so far had a colour
  while (cursor.next_line(line)) {
    size_t i = 0;
    while (i < line.size() && is_space(line[i])) ++i;
    line.remove_prefix(i);
    if (line.size() < 2 || !is_space(line[1])) continue;
    if (line[0] == 'v') {
      const size_t n = split_words(line.substr(2), words, 6);
      Vec3 p;
      if (n < 3) return obj_error(path, cursor.line(), "malformed vertex");
      for (int a = 0; a < 3; ++a)
        if (!parse_double(words[a], p[a]))
          return obj_error(path, cursor.line(), "malformed vertex: " + number_problem(words[a]));
      // `v x y z r g b` (colour in [0, 1]): kept only when every vertex has one.
      if (n == 6 && (colored || mesh.vertices.empty())) {
        Rgb color;
        for (int a = 0; a < 3; ++a) {
          double c;
          if (!parse_double(words[3 + a], c))
            return obj_error(path, cursor.line(), "malformed vertex colour: " + number_problem(words[3 + a]));
          color[a] = static_cast<uint8_t>(std::lround(std::clamp(c, 0.0, 1.0) * 255.0));
        }
        mesh.vertex_colors.push_back(color);
        colored = true;
      } else if (colored) {
        colored = false;
        mesh.vertex_colors.clear();
      }
      mesh.vertices.push_back(p);
    } else if (line[0] == 'f') {
      corners.clear();
      std::string_view rest = line.substr(2);
      size_t j = 0;
      while (j < rest.size()) {
        while (j < rest.size() && is_space(rest[j])) ++j;
        if (j >= rest.size()) break;
        const size_t start = j;
        while (j < rest.size() && !is_space(rest[j])) ++j;
        std::string_view corner = rest.substr(start, j - start);
        corner = corner.substr(0, corner.find('/'));
        int64_t index;
        if (!parse_int64(corner, index) || index == 0)
          return obj_error(path, cursor.line(), "malformed face index '" + printable(corner) + "'");
        // Negative indices count back from the last vertex read so far (OBJ rule).
        const int64_t resolved = index > 0 ? index - 1 : static_cast<int64_t>(mesh.vertices.size()) + index;
        if (resolved < 0 || resolved > INT32_MAX)
          return obj_error(path, cursor.line(), "face index " + std::to_string(index) + " out of range");
        corners.push_back(static_cast<int32_t>(resolved));
      }
      if (corners.size() < 3) return obj_error(path, cursor.line(), "face with fewer than 3 corners");
      append_fan(corners.data(), corners.size(), mesh.faces);
    } else {
      continue;
    }
    if (++n_records > options.max_elements) return input_error(path + ": too many elements");
  }
  return {};
}

std::string write_obj(const Mesh& mesh) {
  std::string out;
  out.reserve(mesh.vertices.size() * 40 + mesh.faces.size() * 24);
  const bool colors = mesh.vertex_colors.size() == mesh.vertices.size() && !mesh.vertices.empty();
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Vec3& v = mesh.vertices[i];
    out += "v ";
    append_number(out, v[0]);
    out += ' ';
    append_number(out, v[1]);
    out += ' ';
    append_number(out, v[2]);
    if (colors)
      for (uint8_t c : mesh.vertex_colors[i]) {
        out += ' ';
        append_number(out, c / 255.0);
      }
    out += '\n';
  }
  for (const Face& f : mesh.faces) {
    out += "f ";
    out += std::to_string(f[0] + 1);
    out += ' ';
    out += std::to_string(f[1] + 1);
    out += ' ';
    out += std::to_string(f[2] + 1);
    out += '\n';
  }
  return out;
}

}  // namespace mm::mesh_io
