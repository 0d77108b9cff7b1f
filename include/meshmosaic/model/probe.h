// What `meshmosaic-probe` does, as a library call: run the encoder once on a point file, feed a
// token file through incremental decoding one token at a time, and write the raw float32
// results (little-endian, row-major, no header) for comparison with a reference:
//   logits  (n_tokens, vocab)               row i = logits for the token after token i
//   cond    (n_latents + 1, n_embd)         optional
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
