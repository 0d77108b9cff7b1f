// Segmentation of the input shape into patches: one label per face, patches edge-connected
// (see docs/pipeline.md for the methods and why `auto` works the way it does).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/pipeline/face_graph.h"

namespace mm {

enum class SegmentMode { automatic, random, components, none, labels };

struct SegmentOptions {
  SegmentMode mode = SegmentMode::automatic;
  int patch_faces = 2000;      // upper bound on input faces per patch (auto); mean size (random)
  int min_patch_faces = 0;     // slivers below this are merged (0: patch_faces / 20, at least 8)
  uint64_t seed = 0;           // random mode
  int up_axis = 1;             // 0 x, 1 y, 2 z (--up): auto splits a region from its lowest face
  std::string labels_path;     // labels mode: one integer per line, one line per face of the input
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

// `mesh` is the cleaned input (no degenerate faces): its face k is face input_face[k] of the
// n_input_faces faces the input had as read (CleanReport::input_face, n_input_faces), which is
// what a labels file counts. Errors: options out of range (usage); no faces, labels file
// missing, malformed or not of n_input_faces labels (bad_input: the message names the file, and
// the line when one line is at fault).
// `graph`: the graph to segment instead of the mesh's dual graph (a point cloud's, face_graph.h).
Result<Segmentation> segment_mesh(const Mesh& mesh, const SegmentOptions& options,
                                  const std::vector<int32_t>& input_face, size_t n_input_faces,
                                  const FaceGraph* graph = nullptr);
// The same for a mesh whose faces are the input's (cleaning dropped none).
Result<Segmentation> segment_mesh(const Mesh& mesh, const SegmentOptions& options);

// Splits every label into its edge-connected pieces and renumbers labels in order of each
// patch's lowest face index. Returns the number of patches.
int32_t split_disconnected_labels(const Mesh& mesh, std::vector<int32_t>& labels);

}  // namespace mm
