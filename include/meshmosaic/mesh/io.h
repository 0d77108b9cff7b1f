// Mesh files: OBJ, PLY (ascii and binary), OFF, STL (ascii and binary) and Draco .drc, read and
// written by extension. Readers triangulate polygons as a fan from their first corner, weld exact
// duplicate vertices and flatten groups/objects into one mesh. Writers write to a temporary file
// and rename it, so a failed write leaves no partial output.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"

namespace mm {

enum class MeshFormat { obj, ply, off, stl, drc };

// From the file extension (case-insensitive). Error names the path.
Result<MeshFormat> mesh_format_from_path(const std::string& path);

struct ReadOptions {
  bool weld_exact_duplicates = true;  // merge vertices with bit-identical coordinates
  // Upper bound on elements a header may announce before we refuse the file (no unbounded
  // allocation from a lying header). Real counts are further bounded by the file's size.
  uint64_t max_elements = 1ull << 31;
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

// Errors (ErrorCode::bad_input, message "<path>: <problem>"): missing or unreadable file,
// unknown extension, empty or truncated file, malformed content, NaN/infinite coordinates,
// face indices out of range, no faces.
Result<Mesh> read_mesh(const std::string& path, const ReadOptions& options = {});
// The same on bytes already in memory; `name` stands for the path in messages.
Result<Mesh> read_mesh_data(std::string_view data, MeshFormat format, const std::string& name,
                            const ReadOptions& options = {});

struct WriteOptions {
  bool binary = true;         // PLY and STL: binary (default) or ascii
  bool face_colors = true;    // PLY: write mesh.face_colors when present
};

// Checks, before any work is done, that the path has a known extension and that its directory
// exists and is writable.
Status check_output_path(const std::string& path);

// Written atomically (core/atomic_file.h): a failed write leaves no file and an earlier one as it was.
Status write_mesh(const std::string& path, const Mesh& mesh, const WriteOptions& options = {});

}  // namespace mm
