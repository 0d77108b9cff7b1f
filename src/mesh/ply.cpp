// Stanford PLY, ascii and binary (either byte order). Reads the `vertex` element's x, y, z and the
// `face` element's vertex_indices / vertex_index list (both with optional red/green/blue); every other
// element and property is skipped. Writes binary little-endian or ascii, with optional face colours.
#include <algorithm>
#include <bit>
#include <cstring>
#include <optional>
#include <string>

#include "io_common.h"

namespace mm::mesh_io {

namespace {

enum class PlyType { i8, u8, i16, u16, i32, u32, f32, f64 };

std::optional<PlyType> parse_ply_type(std::string_view s) {
  if (s == "char" || s == "int8") return PlyType::i8;
  if (s == "uchar" || s == "uint8") return PlyType::u8;
  if (s == "short" || s == "int16") return PlyType::i16;
  if (s == "ushort" || s == "uint16") return PlyType::u16;
  if (s == "int" || s == "int32") return PlyType::i32;
  if (s == "uint" || s == "uint32") return PlyType::u32;
  if (s == "float" || s == "float32") return PlyType::f32;
  if (s == "double" || s == "float64") return PlyType::f64;
  return std::nullopt;
}

size_t ply_type_size(PlyType t) {
  switch (t) {
    case PlyType::i8: case PlyType::u8: return 1;
    case PlyType::i16: case PlyType::u16: return 2;
    case PlyType::i32: case PlyType::u32: case PlyType::f32: return 4;
    case PlyType::f64: return 8;
  }
  return 1;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::f32;
  bool is_list = false;
  PlyType count_type = PlyType::u8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyFormat { ascii, binary_le, binary_be };

// Reads typed values from the body, binary or ascii, never past the end.
class PlyReader {
 public:
  PlyReader(std::string_view body, PlyFormat format) : body_(body), format_(format) {}

  size_t remaining() const { return body_.size() - pos_; }
  // The last failed read found a number, but NaN or infinite (refused where it is read).
  bool non_finite() const { return non_finite_; }

  bool read(PlyType type, double& out) {
    if (!read_any(type, out)) return false;
    non_finite_ = !std::isfinite(out);
    return !non_finite_;
  }

 private:
  bool read_any(PlyType type, double& out) {
    if (format_ == PlyFormat::ascii) return read_ascii(out);
    const size_t n = ply_type_size(type);
    if (remaining() < n) return false;
    unsigned char bytes[8];
    std::memcpy(bytes, body_.data() + pos_, n);
    pos_ += n;
    if (format_ == PlyFormat::binary_be) std::reverse(bytes, bytes + n);
    switch (type) {
      case PlyType::i8: { int8_t v; std::memcpy(&v, bytes, 1); out = v; break; }
      case PlyType::u8: { uint8_t v; std::memcpy(&v, bytes, 1); out = v; break; }
      case PlyType::i16: { int16_t v; std::memcpy(&v, bytes, 2); out = v; break; }
      case PlyType::u16: { uint16_t v; std::memcpy(&v, bytes, 2); out = v; break; }
      case PlyType::i32: { int32_t v; std::memcpy(&v, bytes, 4); out = v; break; }
      case PlyType::u32: { uint32_t v; std::memcpy(&v, bytes, 4); out = v; break; }
      case PlyType::f32: { float v; std::memcpy(&v, bytes, 4); out = v; break; }
      case PlyType::f64: { double v; std::memcpy(&v, bytes, 8); out = v; break; }
    }
    return true;
  }

  bool read_ascii(double& out) {
    while (pos_ < body_.size() && std::isspace(static_cast<unsigned char>(body_[pos_]))) ++pos_;
    const size_t start = pos_;
    while (pos_ < body_.size() && !std::isspace(static_cast<unsigned char>(body_[pos_]))) ++pos_;
    if (pos_ == start) return false;
    // parse_double refuses NaN and infinity; read them here so that read() names the problem.
    std::string_view word = body_.substr(start, pos_ - start);
    if (!word.empty() && word.front() == '+') word.remove_prefix(1);
    const auto [ptr, ec] = std::from_chars(word.data(), word.data() + word.size(), out);
    return ec == std::errc() && ptr == word.data() + word.size();
  }

  std::string_view body_;
  PlyFormat format_;
  size_t pos_ = 0;
  bool non_finite_ = false;
};

Status ply_error(const std::string& path, const std::string& what) { return input_error(path + ": " + what); }

}  // namespace

Status read_ply(const std::string& path, std::string_view data, Mesh& mesh, const ReadOptions& options,
                std::vector<Vec3>* normals) {
  TextCursor cursor(data);
  std::string_view line;
  if (!cursor.next_line(line) || line != "ply") return ply_error(path, "not a PLY file (missing 'ply' magic)");
  std::optional<PlyFormat> format;
  std::vector<PlyElement> elements;
  bool header_done = false;
  std::string_view words[6];
  while (cursor.next_line(line)) {
    const size_t n = split_words(line, words, 6);
    if (n == 0) continue;
    const std::string_view key = words[0];
    if (cursor.at_end() && key != "end_header") break;  // the file ends inside the header
    if (key == "end_header") {
      header_done = true;
      break;
    } else if (key == "comment" || key == "obj_info") {
      continue;
    } else if (key == "format") {
      if (n < 2) return ply_error(path, "malformed PLY format line");
      if (words[1] == "ascii") format = PlyFormat::ascii;
      else if (words[1] == "binary_little_endian") format = PlyFormat::binary_le;
      else if (words[1] == "binary_big_endian") format = PlyFormat::binary_be;
      else return ply_error(path, "unknown PLY format '" + printable(words[1]) + "'");
    } else if (key == "element") {
      int64_t count;
      if (n < 3 || !parse_int64(words[2], count) || count < 0)
        return ply_error(path, "malformed PLY element line");
      if (static_cast<uint64_t>(count) > options.max_elements)
        return ply_error(path, "PLY header claims " + std::to_string(count) + " '" + printable(words[1]) + "'" +
                                   " elements, more than the limit");
      elements.push_back({std::string(words[1]), static_cast<uint64_t>(count), {}});
    } else if (key == "property") {
      if (elements.empty()) return ply_error(path, "PLY property before any element");
      PlyProperty prop;
      if (n >= 5 && words[1] == "list") {
        const auto count_type = parse_ply_type(words[2]);
        const auto item_type = parse_ply_type(words[3]);
        if (!count_type || !item_type) return ply_error(path, "unknown PLY list property type");
        prop = {std::string(words[4]), *item_type, true, *count_type};
      } else if (n >= 3) {
        const auto type = parse_ply_type(words[1]);
        if (!type) return ply_error(path, "unknown PLY property type '" + printable(words[1]) + "'");
        prop = {std::string(words[2]), *type, false, PlyType::u8};
      } else {
        return ply_error(path, "malformed PLY property line");
      }
      elements.back().properties.push_back(prop);
    } else {
      return ply_error(path, "unexpected PLY header line '" + printable(line, 40) + "'");
    }
  }
  if (!header_done) return ply_error(path, "truncated PLY header (no end_header)");
  if (!format) return ply_error(path, "PLY header has no format line");

  PlyReader reader(data.substr(cursor.offset()), *format);
  std::vector<int32_t> corners;
  bool have_vertices = false;
  for (const PlyElement& element : elements) {
    const bool is_vertex = element.name == "vertex";
    const bool is_face = element.name == "face";
    std::string shown = "'";  // built in steps: "'" + std::string&& trips GCC 12's -Wrestrict
    shown += printable(element.name);
    shown += "'";
    // An element without properties has nothing to read, whatever its count: skip it without a
    // loop (a count of 2^31 would otherwise spin for seconds per header line).
    if (element.properties.empty() && !is_vertex && !is_face) continue;
    // Even an empty item needs a byte (ascii) or its fixed-size fields (binary): refuse counts the
    // remaining bytes cannot hold before reserving anything.
    size_t min_item_bytes = std::max<size_t>(1, 2 * element.properties.size());  // "0 " per value
    if (*format != PlyFormat::ascii) {
      min_item_bytes = 0;
      for (const PlyProperty& p : element.properties)
        min_item_bytes += p.is_list ? ply_type_size(p.count_type) : ply_type_size(p.type);
    }
    if (min_item_bytes > 0 && element.count > reader.remaining() / min_item_bytes)
      return ply_error(path, "truncated PLY file: " + shown + " element claims " +
                                 std::to_string(element.count) + " items");
    int xyz[3] = {-1, -1, -1}, rgb[3] = {-1, -1, -1}, nxyz[3] = {-1, -1, -1}, index_prop = -1;
    for (size_t k = 0; k < element.properties.size(); ++k) {
      const std::string& name = element.properties[k].name;
      if (is_vertex && name == "x") xyz[0] = static_cast<int>(k);
      if (is_vertex && name == "y") xyz[1] = static_cast<int>(k);
      if (is_vertex && name == "z") xyz[2] = static_cast<int>(k);
      if (is_vertex && name == "nx") nxyz[0] = static_cast<int>(k);
      if (is_vertex && name == "ny") nxyz[1] = static_cast<int>(k);
      if (is_vertex && name == "nz") nxyz[2] = static_cast<int>(k);
      if (is_face && element.properties[k].is_list && (name == "vertex_indices" || name == "vertex_index"))
        index_prop = static_cast<int>(k);
      if ((is_face || is_vertex) && !element.properties[k].is_list) {
        if (name == "red") rgb[0] = static_cast<int>(k);
        if (name == "green") rgb[1] = static_cast<int>(k);
        if (name == "blue") rgb[2] = static_cast<int>(k);
      }
    }
    if (is_vertex) {
      if (xyz[0] < 0 || xyz[1] < 0 || xyz[2] < 0) return ply_error(path, "PLY vertex element lacks x, y or z");
      mesh.vertices.reserve(element.count);
      have_vertices = true;
    }
    if (is_face && index_prop < 0) return ply_error(path, "PLY face element has no vertex_indices list");
    const bool has_colors = rgb[0] >= 0 && rgb[1] >= 0 && rgb[2] >= 0;
    // Colours are bytes, or (float and double properties) fractions of 1.
    double color_scale[3] = {1, 1, 1};
    for (int a = 0; a < 3 && has_colors; ++a) {
      const PlyType t = element.properties[rgb[a]].type;
      if (t == PlyType::f32 || t == PlyType::f64) color_scale[a] = 255.0;
    }
    if (has_colors && is_vertex) mesh.vertex_colors.reserve(element.count);
    const bool has_normals = normals && is_vertex && nxyz[0] >= 0 && nxyz[1] >= 0 && nxyz[2] >= 0;
    if (has_normals) normals->reserve(element.count);
    uint64_t item = 0;
    const auto read_error = [&] {
      if (reader.non_finite())
        return ply_error(path, shown + " " + std::to_string(item) + " holds a NaN or infinite value");
      return ply_error(path, "truncated PLY file in " + shown);
    };
    for (; item < element.count; ++item) {
      Vec3 p = Vec3::Zero(), n = Vec3::Zero();
      Rgb color = {0, 0, 0};
      corners.clear();
      for (size_t k = 0; k < element.properties.size(); ++k) {
        const PlyProperty& prop = element.properties[k];
        if (prop.is_list) {
          double count;
          if (!reader.read(prop.count_type, count)) return read_error();
          if (!(count >= 0) || count > static_cast<double>(reader.remaining()))
            return ply_error(path, "bad PLY list length in " + shown + " " + std::to_string(item));
          const size_t len = static_cast<size_t>(count);
          for (size_t c = 0; c < len; ++c) {
            double value;
            if (!reader.read(prop.type, value)) return read_error();
            if (static_cast<int>(k) == index_prop) {
              if (!(value >= 0) || value > INT32_MAX || value != static_cast<double>(static_cast<int64_t>(value)))
                return ply_error(path, "face " + std::to_string(item) + " has an invalid vertex index");
              corners.push_back(static_cast<int32_t>(value));
            }
          }
        } else {
          double value;
          if (!reader.read(prop.type, value)) return read_error();
          for (int a = 0; a < 3; ++a) {
            if (static_cast<int>(k) == xyz[a]) p[a] = value;
            if (static_cast<int>(k) == nxyz[a]) n[a] = value;
            if (has_colors && static_cast<int>(k) == rgb[a])
              color[a] = static_cast<uint8_t>(std::lround(std::clamp(value * color_scale[a], 0.0, 255.0)));
          }
        }
      }
      if (is_vertex) {
        mesh.vertices.push_back(p);
        if (has_colors) mesh.vertex_colors.push_back(color);
        if (has_normals) normals->push_back(n);
      }
      if (is_face) {
        if (corners.size() < 3) return ply_error(path, "face " + std::to_string(item) + " has fewer than 3 corners");
        append_fan(corners.data(), corners.size(), mesh.faces);
        if (has_colors) mesh.face_colors.resize(mesh.faces.size(), color);
      }
    }
  }
  if (!have_vertices) return ply_error(path, "PLY file has no vertex element");
  return {};
}

namespace {

bool all_float_exact(const Mesh& mesh) {
  for (const Vec3& v : mesh.vertices)
    for (int a = 0; a < 3; ++a)
      if (static_cast<double>(static_cast<float>(v[a])) != v[a]) return false;
  return true;
}

}  // namespace

std::string write_ply(const Mesh& mesh, const WriteOptions& options) {
  // float32 when that loses nothing (what most tools expect), double otherwise.
  const bool as_float = all_float_exact(mesh);
  const bool colors = options.face_colors && mesh.face_colors.size() == mesh.faces.size() && !mesh.faces.empty();
  const bool vertex_colors = mesh.vertex_colors.size() == mesh.vertices.size() && !mesh.vertices.empty();
  std::string out = "ply\n";
  out += options.binary ? "format binary_little_endian 1.0\n" : "format ascii 1.0\n";
  out += "comment written by meshmosaic\n";
  out += "element vertex " + std::to_string(mesh.vertices.size()) + "\n";
  const char* type = as_float ? "float" : "double";
  for (const char* axis : {"x", "y", "z"}) out += std::string("property ") + type + " " + axis + "\n";
  if (vertex_colors) out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out += "element face " + std::to_string(mesh.faces.size()) + "\n";
  out += "property list uchar int vertex_indices\n";
  if (colors) out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out += "end_header\n";
  if (options.binary) {
    static_assert(std::endian::native == std::endian::little, "binary writers assume a little-endian host");
    for (size_t i = 0; i < mesh.vertices.size(); ++i) {
      for (int a = 0; a < 3; ++a) {
        if (as_float) append_binary<float>(out, static_cast<float>(mesh.vertices[i][a]));
        else append_binary<double>(out, mesh.vertices[i][a]);
      }
      if (vertex_colors)
        for (uint8_t c : mesh.vertex_colors[i]) append_binary<uint8_t>(out, c);
    }
    for (size_t f = 0; f < mesh.faces.size(); ++f) {
      append_binary<uint8_t>(out, 3);
      for (int32_t idx : mesh.faces[f]) append_binary<int32_t>(out, idx);
      if (colors)
        for (uint8_t c : mesh.face_colors[f]) append_binary<uint8_t>(out, c);
    }
  } else {
    for (size_t i = 0; i < mesh.vertices.size(); ++i) {
      const Vec3& v = mesh.vertices[i];
      append_number(out, v[0]);
      out += ' ';
      append_number(out, v[1]);
      out += ' ';
      append_number(out, v[2]);
      if (vertex_colors)
        for (uint8_t c : mesh.vertex_colors[i]) (out += ' ') += std::to_string(c);
      out += '\n';
    }
    for (size_t f = 0; f < mesh.faces.size(); ++f) {
      out += '3';
      for (int32_t idx : mesh.faces[f]) (out += ' ') += std::to_string(idx);
      if (colors)
        for (uint8_t c : mesh.face_colors[f]) (out += ' ') += std::to_string(c);
      out += '\n';
    }
  }
  return out;
}

}  // namespace mm::mesh_io
