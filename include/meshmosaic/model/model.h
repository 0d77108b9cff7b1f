// The engine's read-only model: config + weight views + derived constants. One Model can serve
// any number of Sessions (per-generation state) at once; it is never modified after create().
//
//   MM_ASSIGN_OR_RETURN(ValidConfig config, ValidConfig::make(model_config));
//   MM_ASSIGN_OR_RETURN(ModelWeights weights, bind_weights(config, source));
//   MM_ASSIGN_OR_RETURN(Model model, Model::create(config, weights));
//   MM_ASSIGN_OR_RETURN(Condition cond, encode_condition(model, points, n_points, n_threads));
//   MM_ASSIGN_OR_RETURN(Session session, Session::create(model, cond, n_threads));
//   MM_ASSIGN_OR_RETURN(auto logits, session.begin(prompt));   // prefill
//   ... token = sampler.sample(logits); logits = session.step(token) ...
#pragma once

#include <cstdint>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/arch/config.h"
#include "meshmosaic/arch/tensors.h"

namespace mm {

class Model {
 public:
  // Precomputes the RoPE frequencies and the per-level strides. `weights` must come from
  // bind_weights(config, ...) (an error if they were bound for another shape).
  static Result<Model> create(const ValidConfig& config, ModelWeights weights);

  const ModelConfig& config() const { return config_; }
  const ModelWeights& weights() const { return weights_; }
  // θ_i = float(1 / base^(2i / head_size)), i < head_size / 2.
  const std::vector<float>& rope_theta() const { return rope_theta_; }
  // Product of the shorten factors of the levels above `level` (1 at level 0).
  int64_t level_stride(int level) const { return level_stride_[level]; }
  // KV slots per attention layer at `level`: tokens of that level inside one window.
  int64_t level_capacity(int level) const { return level_capacity_[level]; }

  // Bytes of weights one decoding step reads on average (levels below 0 run every stride-th
  // step; cross-attention K/V and the KV cache excluded), for the roofline.
  double decode_weight_bytes_per_token() const;
  // Multiply-adds of the weight products of one decoding step, on the same average.
  double decode_multiply_adds_per_token() const;

 private:
  ModelConfig config_;
  ModelWeights weights_;
  std::vector<float> rope_theta_;
  std::vector<int64_t> level_stride_;
  std::vector<int64_t> level_capacity_;
};

// The cross-attention context: (n_tokens, n_embd), row-major.
struct Condition {
  int n_tokens = 0;
  int n_embd = 0;
  std::vector<float> data;  // (n_tokens, n_embd)
};

}  // namespace mm
