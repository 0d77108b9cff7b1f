// The main job behind `meshmosaic IN OUT`. Until the model lands this is a real pass-through of
// the I/O path: read, clean, write.
#pragma once

#include <string>

#include "meshmosaic/core/status.h"

namespace mm {

struct RunOptions {
  std::string input_path;
  std::string output_path;
  int threads = 0;      // 0: OpenMP default (all cores)
  bool quiet = false;   // no progress or summary on stderr
};

struct RunSummary {
  size_t input_vertices = 0, input_faces = 0;
  size_t output_vertices = 0, output_faces = 0;
  size_t dropped_faces = 0;
  size_t boundary_edges = 0, non_manifold_edges = 0;
};

// Checks the output path before any work, so a bad path fails fast and no partial file is left.
Result<RunSummary> run_meshmosaic(const RunOptions& options);

}  // namespace mm
