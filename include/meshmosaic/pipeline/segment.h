// Segmentation of the input shape into patches: one label per face, patches edge-connected
// (see docs/pipeline.md for the methods and why `auto` works the way it does).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"

namespace mm {

enum class SegmentMode { automatic, random, components, none, labels };

struct SegmentOptions {
  SegmentMode mode = SegmentMode::automatic;
  int patch_faces = 2000;      // upper bound on input faces per patch (auto); mean size (random)
  int min_patch_faces = 0;     // slivers below this are merged (0: patch_faces / 20, at least 8)
  uint64_t seed = 0;           // random mode
  std::string labels_path;     // labels mode: one integer per line, in face order
};

// Patch size for a model whose level-0 window is `window` tokens: the paper's 2000 faces per patch
// belong to DeepMesh's 9000-token window, so the size scales with the window (168 for 756).
int patch_faces_for_window(int window);

// Parses "auto", "random", "components", "none" or "labels:FILE".
Result<SegmentOptions> parse_segment_mode(const std::string& text);

struct Segmentation {
  std::vector<int32_t> labels;  // (n_faces): patch id per face, 0 .. n_patches-1
  int32_t n_patches = 0;
};

// `mesh` must be clean (no degenerate faces). Errors: labels file missing, malformed, wrong count.
Result<Segmentation> segment_mesh(const Mesh& mesh, const SegmentOptions& options);

// Reads per-face labels (one non-negative integer per line, blank lines ignored); the count must
// equal n_faces. Errors name the file and the line.
Result<std::vector<int32_t>> read_face_labels(const std::string& path, size_t n_faces);

// Splits every label into its edge-connected pieces and renumbers labels in order of each
// patch's lowest face index. Returns the number of patches.
int32_t split_disconnected_labels(const Mesh& mesh, std::vector<int32_t>& labels);

}  // namespace mm
