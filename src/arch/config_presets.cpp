// The named presets and the extension switches of a ModelConfig.
#include <string>

#include "meshmosaic/arch/config.h"

namespace mm {

std::vector<std::string> preset_names() { return {"tiny", "small", "deepmesh-0.5b"}; }

Result<ModelConfig> preset_config(std::string_view name) {
  ModelConfig c;  // the struct defaults are DeepMesh 0.5B
  if (name == "deepmesh-0.5b") return c;
  if (name == "tiny") {
    // Every width differs from the others (16, 40, 24, 20) so a transposed or mixed-up
    // tensor fails a shape check instead of passing silently.
    c.decoder.n_embd = 16;
    c.decoder.n_head = 2;
    c.decoder.head_size = 8;
    c.decoder.intermediate_size = 40;
    c.decoder.levels = {{1, 1, 3}, {1, 1, 3}, {2, 0, 0}};
    c.decoder.window = 90;
    c.decoder.slide = 45;
    c.encoder.width = 24;
    c.encoder.n_head = 2;
    c.encoder.n_latents = 16;
    c.encoder.n_layers = 1;
    c.encoder.mlp_ratio = 2;
    c.encoder.cond_dim = 20;
    c.encoder.n_points = 256;
    return c;
  }
  if (name == "small") {
    c.decoder.n_embd = 128;
    c.decoder.n_head = 4;
    c.decoder.head_size = 32;
    c.decoder.intermediate_size = 512;
    c.decoder.levels = {{2, 2, 3}, {2, 2, 3}, {2, 0, 0}};
    c.decoder.window = 1800;
    c.decoder.slide = 900;
    c.encoder.width = 96;
    c.encoder.n_head = 4;
    c.encoder.n_latents = 64;
    c.encoder.n_layers = 2;
    c.encoder.cond_dim = 112;
    c.encoder.n_points = 4096;
    return c;
  }
  std::string known;
  for (const std::string& n : preset_names()) known += (known.empty() ? "" : ", ") + n;
  return usage_error("unknown preset '" + std::string(name) + "' (known: " + known + ")");
}

int default_gru_hidden(const ModelConfig& config) { return config.decoder.n_embd / 2 > 0 ? config.decoder.n_embd / 2 : 1; }

Status enable_extensions(ModelConfig& config, std::string_view list, int gru_hidden) {
  if (list.empty() || list == "none") return {};
  size_t start = 0;
  while (start <= list.size()) {
    const size_t comma = list.find(',', start);
    const std::string_view item = list.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
    if (item == "gru") {
      config.extensions.boundary_gru = true;
      config.extensions.gru_hidden = gru_hidden > 0 ? gru_hidden : default_gru_hidden(config);
    } else if (item == "global") {
      config.extensions.global_condition = true;
    } else if (item == "prefix") {
      config.extensions.boundary_prefix = true;
    } else {
      return usage_error("unknown extension '" + std::string(item) + "' (known: gru, global, prefix)");
    }
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return {};
}

}  // namespace mm
