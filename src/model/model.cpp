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

namespace {

// Σ over the weight products of one decoding step, on average, of measure(matrix) (+ `per_vector`
// for each norm and the embedding row): levels below 0 run every stride-th step.
template <class Measure>
double per_token(const ModelConfig& config, const ModelWeights& weights, const std::vector<int64_t>& level_stride,
                 Measure measure, double per_norm, double per_embedding) {
  const DecoderConfig& d = config.decoder;
  // Per block and token: q | k | v, proj, cross q and out, SwiGLU, three norms.
  auto block = [&](const BlockWeights& w) {
    return measure(w.attn_qkv) + measure(w.attn_proj) + measure(w.cross_q) + measure(w.cross_out) + measure(w.mlp_w1) +
           measure(w.mlp_w2) + measure(w.mlp_w3) + 3 * per_norm;
  };
  const DecoderWeights& dw = weights.decoder;
  double total = measure(dw.lm_head) + per_norm + per_embedding;  // lm_head, ln_f, the embedding row
  for (int l = 0; l < config.n_levels(); ++l) {
    const LevelWeights& lw = dw.levels[l];
    double per_run = 0.0;
    for (const BlockWeights& w : lw.pre) per_run += block(w);
    for (const BlockWeights& w : lw.post) per_run += block(w);
    // down (C, K·C) and up (K·C, C) run once per K tokens of this level.
    if (d.levels[l].shorten > 0) per_run += (measure(lw.down_w) + measure(lw.up_w)) / d.levels[l].shorten;
    total += per_run / double(level_stride[l]);
  }
  return total;
}

}  // namespace

double Model::decode_weight_bytes_per_token() const {
  const double C = config_.decoder.n_embd;
  const kernels::Matrix& wte = weights_.decoder.wte;
  return per_token(
      config_, weights_, level_stride_, [](const kernels::Matrix& w) { return double(w.n_bytes()); },
      C * sizeof(float), double(dtype_row_bytes(wte.dtype, wte.cols)));
}

double Model::decode_multiply_adds_per_token() const {
  return per_token(
      config_, weights_, level_stride_, [](const kernels::Matrix& w) { return double(w.rows) * double(w.cols); }, 0.0, 0.0);
}

}  // namespace mm
