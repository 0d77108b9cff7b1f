// STL, binary and ascii. STL stores a triangle soup; the reader's weld of exact duplicates
// (ReadOptions) rebuilds the shared vertices.
#include <cstring>
#include <string>

#include "io_common.h"

namespace mm::mesh_io {

namespace {

bool starts_with_solid(std::string_view data) {
  size_t i = 0;
  while (i < data.size() && std::isspace(static_cast<unsigned char>(data[i]))) ++i;
  return data.substr(i, 5) == "solid";
}

Status read_stl_binary(const std::string& path, std::string_view data, Mesh& mesh) {
  uint32_t n_triangles;
  std::memcpy(&n_triangles, data.data() + 80, 4);
  mesh.vertices.reserve(3 * static_cast<size_t>(n_triangles));
  mesh.faces.reserve(n_triangles);
  for (uint32_t t = 0; t < n_triangles; ++t) {
    const char* record = data.data() + 84 + 50 * static_cast<size_t>(t);
    float xyz[9];
    std::memcpy(xyz, record + 12, sizeof(xyz));
    for (float x : xyz)
      if (!std::isfinite(x))
        return input_error(path + ": triangle " + std::to_string(t) + " has a NaN or infinite coordinate");
    const int32_t base = static_cast<int32_t>(mesh.vertices.size());
    for (int c = 0; c < 3; ++c) mesh.vertices.emplace_back(xyz[3 * c], xyz[3 * c + 1], xyz[3 * c + 2]);
    mesh.faces.push_back({base, base + 1, base + 2});
  }
  return {};
}

Status read_stl_ascii(const std::string& path, std::string_view text, Mesh& mesh, const ReadOptions& options) {
  TextCursor cursor(text);
  std::string_view line, words[4];
  std::vector<int32_t> corners;
  bool in_facet = false;
  while (cursor.next_line(line)) {
    const size_t n = split_words(line, words, 4);
    if (n == 0) continue;
    const auto at = [&](const std::string& what) {
      return input_error(path + ": line " + std::to_string(cursor.line()) + ": " + what);
    };
    if (words[0] == "facet") {
      if (in_facet) return at("facet inside a facet");
      in_facet = true;
      corners.clear();
    } else if (words[0] == "vertex") {
      if (!in_facet) return at("vertex outside a facet");
      Vec3 p;
      if (n < 4) return at("malformed vertex");
      for (int a = 0; a < 3; ++a)
        if (!parse_double(words[1 + a], p[a])) return at("malformed vertex: " + number_problem(words[1 + a]));
      corners.push_back(static_cast<int32_t>(mesh.vertices.size()));
      mesh.vertices.push_back(p);
      if (mesh.vertices.size() > options.max_elements) return input_error(path + ": too many elements");
    } else if (words[0] == "endfacet") {
      if (!in_facet || corners.size() < 3) return at("facet with fewer than 3 vertices");
      append_fan(corners.data(), corners.size(), mesh.faces);
      in_facet = false;
    } else if (words[0] != "solid" && words[0] != "endsolid" && words[0] != "outer" && words[0] != "endloop") {
      return at("unexpected ascii STL keyword");
    }
  }
  if (in_facet) return input_error(path + ": truncated ascii STL (unterminated facet)");
  return {};
}

}  // namespace

Status read_stl(const std::string& path, std::string_view data, Mesh& mesh, const ReadOptions& options) {
  if (data.size() >= 84) {
    uint32_t n_triangles;
    std::memcpy(&n_triangles, data.data() + 80, 4);
    if (84 + 50 * static_cast<uint64_t>(n_triangles) == data.size()) {
      if (n_triangles > options.max_elements) return input_error(path + ": too many triangles");
      return read_stl_binary(path, data, mesh);
    }
  }
  if (starts_with_solid(data)) return read_stl_ascii(path, data, mesh, options);
  if (data.size() < 84) return input_error(path + ": truncated binary STL (shorter than its 84-byte header)");
  uint32_t n_triangles;
  std::memcpy(&n_triangles, data.data() + 80, 4);
  return input_error(path + ": binary STL claims " + std::to_string(n_triangles) + " triangles (" +
                     std::to_string(84 + 50 * static_cast<uint64_t>(n_triangles)) + " bytes) but the file has " +
                     std::to_string(data.size()) + " bytes");
}

std::string write_stl(const Mesh& mesh, const WriteOptions& options) {
  std::string out;
  const auto normal_of = [&](size_t f) -> Vec3 {
    const Vec3 n = face_cross(mesh, f);
    const double len = n.norm();
    return len > 0 ? Vec3(n / len) : Vec3(Vec3::Zero());
  };
  if (options.binary) {
    out.reserve(84 + 50 * mesh.faces.size());
    std::string header = "binary STL written by meshmosaic";
    header.resize(80, ' ');
    out += header;
    append_binary<uint32_t>(out, static_cast<uint32_t>(mesh.faces.size()));
    for (size_t f = 0; f < mesh.faces.size(); ++f) {
      const Vec3 n = normal_of(f);
      for (int a = 0; a < 3; ++a) append_binary<float>(out, static_cast<float>(n[a]));
      for (int32_t vi : mesh.faces[f])
        for (int a = 0; a < 3; ++a) append_binary<float>(out, static_cast<float>(mesh.vertices[vi][a]));
      append_binary<uint16_t>(out, 0);
    }
    return out;
  }
  out = "solid meshmosaic\n";
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const Vec3 n = normal_of(f);
    out += "facet normal ";
    for (int a = 0; a < 3; ++a) {
      append_number(out, static_cast<float>(n[a]));
      out += a < 2 ? " " : "\n";
    }
    out += "outer loop\n";
    for (int32_t vi : mesh.faces[f]) {
      out += "vertex ";
      for (int a = 0; a < 3; ++a) {
        append_number(out, static_cast<float>(mesh.vertices[vi][a]));
        out += a < 2 ? " " : "\n";
      }
    }
    out += "endloop\nendfacet\n";
  }
  out += "endsolid meshmosaic\n";
  return out;
}

}  // namespace mm::mesh_io
