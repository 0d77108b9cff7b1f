// Mesh files: OBJ, PLY (ascii and binary), OFF, STL (ascii and binary), Draco .drc and glTF 2.0
// (.gltf, .glb), read and written by extension (mesh_formats() lists them). Readers triangulate
// polygons as a fan from their first corner, weld exact duplicate vertices and flatten
// groups/objects/nodes into one mesh. Writers write to a temporary file and rename it, so a failed
// write leaves no partial output.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"

namespace mm {

enum class MeshFormat { obj, ply, off, stl, drc, gltf, glb, xyz, pts, npy };

// The one list of formats: help texts, the README and examples/run-dataset.sh agree with it.
struct MeshFormatInfo {
  MeshFormat format;
  std::string_view extension;  // ".obj"
  std::string_view name;       // "Wavefront OBJ"
  bool points_only = false;    // a point cloud format (mesh/point_cloud.h): read, never written
};
std::span<const MeshFormatInfo> mesh_formats();
// The extensions, space-separated: ".obj .ply .off .stl .drc .gltf .glb .xyz .pts .npy";
// `meshes_only`: only the formats that hold faces (every one of them can also be written).
std::string mesh_extensions(bool meshes_only = false);

// From the file extension (case-insensitive). Error names the path.
Result<MeshFormat> mesh_format_from_path(const std::string& path);

struct ReadOptions {
  bool weld_exact_duplicates = true;  // merge vertices with bit-identical coordinates
  // Upper bound on elements a header may announce before we refuse the file (no unbounded
  // allocation from a lying header). Real counts are further bounded by the file's size.
  uint64_t max_elements = 1ull << 31;
  // Folder a .gltf's external buffers are read from (read_mesh sets it to the file's own); empty:
  // the file may use embedded data only. URIs leaving the folder are refused either way.
  std::string resource_folder;
  // Where readers put what they skipped on purpose (e.g. glTF point and line primitives), one
  // line each, for the caller to show; nullptr: dropped.
  std::vector<std::string>* notes = nullptr;
};

// Memory budget for untrusted input (docs/fuzzing.md). Every count a file declares is checked
// against the file's size before anything is allocated or looped over from it, so that reading
// n bytes allocates at most kReadBudgetPerByte * n + kReadBudgetSlack bytes at any time (Draco:
// kDracoReadBudgetPerByte). The fuzz targets (tests/fuzz) check these bounds on every input.
inline constexpr uint64_t kReadBudgetPerByte = 64;
inline constexpr uint64_t kDracoReadBudgetPerByte = 16384;
inline constexpr uint64_t kReadBudgetSlack = 64ull << 20;
// What a Draco file may declare: decoded faces (12 bytes each) and attribute values, in bytes per
// byte of file plus a constant. Entropy coding makes real files hold a few faces per byte at most.
inline constexpr uint64_t kDracoDecodedBytesPerFileByte = 1024;
inline constexpr uint64_t kDracoDecodedBytesSlack = 1ull << 20;
// glTF: the JSON becomes tinygltf's object tree (a few hundred bytes per object of a few bytes),
// and node instancing may repeat a mesh, so its budget per byte of file (and external buffers) is
// larger; the mesh it yields is bounded by kReadBudgetPerByte per byte.
inline constexpr uint64_t kGltfReadBudgetPerByte = 512;

// Errors (ErrorCode::bad_input, message "<path>: <problem>"): missing or unreadable file,
// unknown extension, empty or truncated file, malformed content, NaN/infinite coordinates,
// face indices out of range, no faces. options.resource_folder is set to the path's folder.
Result<Mesh> read_mesh(const std::string& path, const ReadOptions& options = {});
// The same on bytes already in memory; `name` stands for the path in messages.
Result<Mesh> read_mesh_data(std::string_view data, MeshFormat format, const std::string& name,
                            const ReadOptions& options = {});

struct WriteOptions {
  bool binary = true;         // PLY and STL: binary (default) or ascii
  bool face_colors = true;    // PLY, glTF: write mesh.face_colors when present
};

// Checks, before any work is done, that the path has a known extension and that its directory
// exists and is writable.
Status check_output_path(const std::string& path);

// Written atomically (core/atomic_file.h): a failed write leaves no file and an earlier one as it was.
Status write_mesh(const std::string& path, const Mesh& mesh, const WriteOptions& options = {});

}  // namespace mm
