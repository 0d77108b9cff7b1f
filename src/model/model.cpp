#include "meshmosaic/model/model.h"

#include "meshmosaic/kernels/kernels.h"

namespace mm {

Result<Model> Model::create(const ModelConfig& config, ModelWeights weights) {
  MM_RETURN_IF_ERROR(validate_config(config));
  const DecoderConfig& d = config.decoder;
  const ExtensionsConfig& x = config.extensions;
  if (static_cast<int>(weights.decoder.levels.size()) != config.n_levels() ||
      static_cast<int>(weights.encoder.blocks.size()) != config.encoder.n_layers || weights.decoder.wte == nullptr ||
      (x.global_condition && weights.extensions.global_w == nullptr) ||
      (x.boundary_gru && weights.extensions.gru_w_ih == nullptr)) {
    return model_error("weights were not bound for this config");
  }
  Model m;
  m.config_ = config;
  m.weights_ = std::move(weights);
  m.rope_theta_.resize(static_cast<size_t>(d.head_size / 2));
  kernels::rope_theta(d.head_size, d.rope_base, m.rope_theta_.data());
  int64_t stride = 1, capacity = d.window;
  for (int l = 0; l < config.n_levels(); ++l) {
    m.level_stride_.push_back(stride);
    m.level_capacity_.push_back(capacity);
    const int k = d.levels[l].shorten;
    if (k > 0) {
      stride *= k;
      capacity = (capacity + k - 1) / k;
    }
  }
  return m;
}

double Model::decode_weight_bytes_per_token() const {
  const DecoderConfig& d = config_.decoder;
  const double C = d.n_embd, I = d.intermediate_size;
  // Per block and token: qkv 3C², proj C², cross q and out 2C², SwiGLU 3CI, norms 3C.
  const double block = 3 * C * C + C * C + 2 * C * C + 3 * C * I + 3 * C;
  double floats = d.vocab_size * C + C + C;  // lm_head, ln_f, the embedding row
  for (int l = 0; l < config_.n_levels(); ++l) {
    const HourglassLevel& lv = d.levels[l];
    double per_run = (lv.n_pre + lv.n_post) * block;
    // down (C, K·C) and up (K·C, C) run once per K tokens of this level: 2·C² per token.
    if (lv.shorten > 0) per_run += 2.0 * C * C;
    floats += per_run / double(level_stride_[l]);
  }
  return floats * sizeof(float);
}

}  // namespace mm
