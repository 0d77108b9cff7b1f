// What `meshmosaic-probe` does, as a library call: run the encoder once on a point file, feed a
// token file through incremental decoding one token at a time, and write the raw float32
// results (little-endian, row-major, no header) for comparison with a reference:
//   logits  (n_tokens, vocab)               row i = logits for the token after token i
//   cond    (context_tokens, n_embd)        optional: the whole cross-attention context
//                                           (local 257, global 257, GRU 1, as the config says)
//   latents (n_latents + 1, encoder width)  optional, the encoder output (ln_post)
#pragma once

#include <string>
#include <vector>

#include "meshmosaic/core/status.h"

namespace mm {

struct ProbeOptions {
  std::string model_path;
  std::string points_path;   // one point per line: x y z then the point features (nx ny nz)
  std::string tokens_path;   // whitespace-separated token ids, usually starting with BOS
  // The global point cloud (same format as points_path); required exactly when the model's
  // extensions.global_condition is on.
  std::string global_points_path;
  // Boundary tokens (whitespace-separated ids, no BOS/EOS) for the GRU and/or the boundary
  // prefix. With the prefix on, the prompt is these tokens (cut as build_patch_prompt does)
  // followed by the first id of tokens_path; logits rows are written for tokens_path only.
  std::string boundary_tokens_path;
  std::string logits_path;
  std::string cond_path;     // empty: not written
  std::string latents_path;  // empty: not written
  int n_threads = 1;
};

// All outputs are written through temporary files renamed at the end: on error none is left.
Status run_probe(const ProbeOptions& options);

// (n_points, n_columns) from a text file with one point per line, values used exactly as given
// (parsed to the nearest float). Blank lines are skipped; any other line must hold exactly
// n_columns finite numbers. Errors (bad_input) name the file and line.
Result<std::vector<float>> read_points_text(const std::string& path, int n_columns);

}  // namespace mm
