// Which model `meshmosaic` uses when it is given no --model: $MESHMOSAIC_MODEL when set, else the
// built-in demo model (docs/demo-model.md), looked for where `cmake --install` puts it
// (<prefix>/share/meshmosaic/demo.mmw, next to <prefix>/bin) and then in the source tree the
// build came from (models/demo.mmw).
#pragma once

#include <optional>
#include <string>

namespace mm {

struct DefaultModel {
  std::string path;
  std::string notice;  // one line for stderr when it is the demo model; empty for $MESHMOSAIC_MODEL
  // The demo model's sampling temperature when --temperature is not given: 0 (greedy). It has
  // learnt its training shapes' patches nearly token for token, and one sampled slip in a patch
  // changes every later patch's boundary (docs/demo-model.md). nullopt for $MESHMOSAIC_MODEL.
  std::optional<float> temperature;
};

// nullopt when there is none (run_meshmosaic then asks for --model). The demo model's notice
// names the meshes listed in the file's provenance ("shapes").
std::optional<DefaultModel> find_default_model();

}  // namespace mm
