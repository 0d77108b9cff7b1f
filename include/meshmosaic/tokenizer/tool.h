// What `meshmosaic-tokenize` does, as a library call (the app only parses arguments).
#pragma once

#include <string>

#include "meshmosaic/core/status.h"

namespace mm {

struct TokenizeToolOptions {
  // Tokenize mode: `input` mesh -> token ids (one line, no BOS/EOS).
  std::string input;
  std::string out;             // --out FILE: write the ids there instead of stdout
  bool no_preprocess = false;  // --no-preprocess: quantization only (coordinates in [-1, 1])
  // Decode mode: --decode TOKENS OUT_MESH.
  std::string decode_tokens;
  std::string decode_mesh;
  bool swap_xz = false;         // --swap-xz: sample.py's x/z swap of the decoded positions
  bool no_postprocess = false;  // --no-postprocess: write the raw triangle soup
  bool stats = false;           // --stats: JSON on stdout instead of the ids
};

// Runs one invocation; returns the text for stdout. Errors: usage for contradictory options,
// bad_input for unreadable/malformed files (message names the file), internal for write failures.
// No output file is left behind on error.
Result<std::string> run_tokenize_tool(const TokenizeToolOptions& options);

}  // namespace mm
