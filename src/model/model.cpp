#include "meshmosaic/model/model.h"

#include "meshmosaic/kernels/kernels.h"

namespace mm {

Result<Model> Model::create(const ValidConfig& valid, ModelWeights weights) {
  const ModelConfig& config = valid;
  const DecoderConfig& d = config.decoder;
  const ExtensionsConfig& x = config.extensions;
  if (static_cast<int>(weights.decoder.levels.size()) != config.n_levels() ||
      static_cast<int>(weights.encoder.blocks.size()) != config.encoder.n_layers || !weights.decoder.wte ||
      (x.global_condition && !weights.extensions.global_w) || (x.boundary_gru && !weights.extensions.gru_w_ih)) {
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
  const double C = d.n_embd;
  auto bytes = [](const kernels::Matrix& w) { return double(w.n_bytes()); };
  // Per block and token: q | k | v, proj, cross q and out, SwiGLU, three f32 norms.
  auto block = [&](const BlockWeights& w) {
    return bytes(w.attn_qkv) + bytes(w.attn_proj) + bytes(w.cross_q) + bytes(w.cross_out) + bytes(w.mlp_w1) +
           bytes(w.mlp_w2) + bytes(w.mlp_w3) + 3 * C * sizeof(float);
  };
  const DecoderWeights& dw = weights_.decoder;
  // lm_head, ln_f, the embedding row
  double total = bytes(dw.lm_head) + C * sizeof(float) + double(dtype_row_bytes(dw.wte.dtype, dw.wte.cols));
  for (int l = 0; l < config_.n_levels(); ++l) {
    const LevelWeights& lw = dw.levels[l];
    double per_run = 0.0;
    for (const BlockWeights& w : lw.pre) per_run += block(w);
    for (const BlockWeights& w : lw.post) per_run += block(w);
    // down (C, K·C) and up (K·C, C) run once per K tokens of this level.
    if (d.levels[l].shorten > 0) per_run += (bytes(lw.down_w) + bytes(lw.up_w)) / d.levels[l].shorten;
    total += per_run / double(level_stride_[l]);
  }
  return total;
}

}  // namespace mm
