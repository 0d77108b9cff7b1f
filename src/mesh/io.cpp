#include "meshmosaic/mesh/io.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <unordered_map>

#include "io_common.h"
#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/core/random.h"

namespace mm {

namespace fs = std::filesystem;

namespace {
constexpr MeshFormatInfo kFormats[] = {
    {MeshFormat::obj, ".obj", "Wavefront OBJ"},
    {MeshFormat::ply, ".ply", "Stanford PLY (ascii or binary)"},
    {MeshFormat::off, ".off", "Object File Format"},
    {MeshFormat::stl, ".stl", "STL (ascii or binary)"},
    {MeshFormat::drc, ".drc", "Draco"},
    {MeshFormat::gltf, ".gltf", "glTF 2.0 (JSON, external or embedded buffers)"},
    {MeshFormat::glb, ".glb", "glTF 2.0 binary"},
    {MeshFormat::xyz, ".xyz", "point cloud text (x y z [nx ny nz])", true},
    {MeshFormat::pts, ".pts", "point cloud text (optional count line, then x y z [nx ny nz])", true},
    {MeshFormat::npy, ".npy", "point cloud NumPy array (N x 3 or N x 6, float32 or float64)", true},
};
}  // namespace

std::span<const MeshFormatInfo> mesh_formats() { return kFormats; }

std::string mesh_extensions(bool meshes_only) {
  std::string out;
  for (const MeshFormatInfo& f : kFormats)
    if (!meshes_only || !f.points_only) (out += out.empty() ? "" : " ") += f.extension;
  return out;
}

Result<MeshFormat> mesh_format_from_path(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  for (const MeshFormatInfo& f : kFormats)
    if (ext == f.extension) return f.format;
  return input_error(path + ": unknown mesh extension '" + printable(ext) + "' (expected one of " +
                     mesh_extensions() + ")");
}

namespace mesh_io {

Result<std::string> read_file(const std::string& path) {
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) return input_error(path + ": no such file");
  if (fs::is_directory(st)) return input_error(path + ": is a directory, not a mesh file");
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (!file) return input_error(path + ": cannot open: " + std::strerror(errno));
  std::string data;
  char buffer[1 << 16];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), file)) > 0) data.append(buffer, n);
  const bool failed = std::ferror(file);
  std::fclose(file);
  if (failed) return input_error(path + ": read error");
  if (data.empty()) return input_error(path + ": empty file");
  return data;
}

namespace {

struct Vec3Hash {
  size_t operator()(const Vec3& v) const {
    uint64_t h = 0;
    for (int a = 0; a < 3; ++a) {
      const double x = v[a] == 0.0 ? 0.0 : v[a];  // -0 and +0 are the same point
      uint64_t bits;
      std::memcpy(&bits, &x, sizeof(bits));
      h = mix64(h ^ bits);
    }
    return h;
  }
};

struct Vec3Equal {
  bool operator()(const Vec3& a, const Vec3& b) const { return a[0] == b[0] && a[1] == b[1] && a[2] == b[2]; }
};

void weld_exact_duplicates(Mesh& mesh) {
  std::unordered_map<Vec3, int32_t, Vec3Hash, Vec3Equal> first_index;
  first_index.reserve(mesh.vertices.size());
  std::vector<int32_t> remap(mesh.vertices.size());
  std::vector<Vec3> welded;
  welded.reserve(mesh.vertices.size());
  const bool colors = !mesh.vertex_colors.empty();
  size_t next = 0;
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    auto [it, inserted] = first_index.try_emplace(mesh.vertices[i], static_cast<int32_t>(welded.size()));
    if (inserted) {
      welded.push_back(mesh.vertices[i]);
      if (colors) mesh.vertex_colors[next++] = mesh.vertex_colors[i];  // the first one's colour
    }
    remap[i] = it->second;
  }
  if (welded.size() == mesh.vertices.size()) return;
  for (Face& f : mesh.faces)
    for (int32_t& v : f) v = remap[v];
  mesh.vertices = std::move(welded);
  if (colors) mesh.vertex_colors.resize(mesh.vertices.size());
}

}  // namespace

Status finish_mesh(const std::string& path, Mesh& mesh, const ReadOptions& options) {
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    if (!mesh.vertices[i].allFinite())
      return input_error(path + ": vertex " + std::to_string(i) + " has a NaN or infinite coordinate");
  }
  const int64_t n_vertices = static_cast<int64_t>(mesh.vertices.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int32_t v : mesh.faces[f]) {
      if (v < 0 || v >= n_vertices)
        return input_error(path + ": face " + std::to_string(f) + " has vertex index " + std::to_string(v) +
                           " out of range (mesh has " + std::to_string(n_vertices) + " vertices)");
    }
  }
  if (mesh.faces.empty()) return input_error(path + ": mesh has no faces");
  if (!mesh.face_colors.empty() && mesh.face_colors.size() != mesh.faces.size()) mesh.face_colors.clear();
  if (!mesh.vertex_colors.empty() && mesh.vertex_colors.size() != mesh.vertices.size()) mesh.vertex_colors.clear();
  if (options.weld_exact_duplicates) weld_exact_duplicates(mesh);
  return {};
}

}  // namespace mesh_io

Result<Mesh> read_mesh(const std::string& path, const ReadOptions& options) {
  MM_ASSIGN_OR_RETURN(const MeshFormat format, mesh_format_from_path(path));
  MM_ASSIGN_OR_RETURN(const std::string data, mesh_io::read_file(path));
  ReadOptions with_folder = options;
  const fs::path parent = fs::path(path).parent_path();
  with_folder.resource_folder = parent.empty() ? "." : parent.string();
  return read_mesh_data(data, format, path, with_folder);
}

Result<Mesh> read_mesh_data(std::string_view data, MeshFormat format, const std::string& path,
                            const ReadOptions& options) {
  if (data.empty()) return input_error(path + ": empty file");
  Mesh mesh;
  Status status;
  try {
    switch (format) {
      case MeshFormat::obj: status = mesh_io::read_obj(path, data, mesh, options); break;
      case MeshFormat::ply: status = mesh_io::read_ply(path, data, mesh, options); break;
      case MeshFormat::off: status = mesh_io::read_off(path, data, mesh, options); break;
      case MeshFormat::stl: status = mesh_io::read_stl(path, data, mesh, options); break;
      case MeshFormat::drc: status = mesh_io::read_drc(path, data, mesh, options); break;
      case MeshFormat::gltf: status = mesh_io::read_gltf(path, data, false, mesh, options); break;
      case MeshFormat::glb: status = mesh_io::read_gltf(path, data, true, mesh, options); break;
      case MeshFormat::xyz:
      case MeshFormat::pts:
      case MeshFormat::npy: return input_error(path + ": a point cloud format, with no faces to read as a mesh");
    }
  } catch (const std::bad_alloc&) {
    return input_error(path + ": out of memory while reading (file too large?)");
  } catch (const std::exception& e) {
    return internal_error(path + ": " + e.what());
  }
  MM_RETURN_IF_ERROR(status);
  MM_RETURN_IF_ERROR(mesh_io::finish_mesh(path, mesh, options));
  return mesh;
}

Status check_output_path(const std::string& path) {
  MM_ASSIGN_OR_RETURN(const MeshFormat format, mesh_format_from_path(path));
  for (const MeshFormatInfo& f : kFormats)
    if (f.format == format && f.points_only)
      return input_error(path + ": " + std::string(f.extension) + " holds point clouds, which are read, not written (write one of " +
                         mesh_extensions(true) + ")");
  return check_output_file(path);
}

Status write_mesh(const std::string& path, const Mesh& mesh, const WriteOptions& options) {
  MM_RETURN_IF_ERROR(check_output_path(path));
  MM_ASSIGN_OR_RETURN(const MeshFormat format, mesh_format_from_path(path));
  std::string bytes;
  try {
    switch (format) {
      case MeshFormat::obj: bytes = mesh_io::write_obj(mesh); break;
      case MeshFormat::ply: bytes = mesh_io::write_ply(mesh, options); break;
      case MeshFormat::off: bytes = mesh_io::write_off(mesh); break;
      case MeshFormat::stl: bytes = mesh_io::write_stl(mesh, options); break;
      case MeshFormat::drc: {
        MM_ASSIGN_OR_RETURN(bytes, mesh_io::write_drc(mesh));
        break;
      }
      case MeshFormat::gltf:
      case MeshFormat::glb: {
        MM_ASSIGN_OR_RETURN(bytes, mesh_io::write_gltf(mesh, format == MeshFormat::glb, options));
        break;
      }
      case MeshFormat::xyz:
      case MeshFormat::pts:
      case MeshFormat::npy: return internal_error(path + ": point cloud formats are not written");  // check_output_path refused it
    }
  } catch (const std::bad_alloc&) {
    return internal_error(path + ": out of memory while encoding the mesh");
  }
  return write_file_atomically(path, bytes);
}

}  // namespace mm
