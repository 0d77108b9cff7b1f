// Read-only views of every tensor the engine runs, bound by name from a TensorSource (the .mmw
// mapping, or an in-memory map in tests). Nothing is copied: the pointers point into the source,
// which must outlive the views. Layouts are those of weights-format/SPEC.md §6 (the q/k/v
// projections are stored as q | k | v blocks, each head-major).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/model/config.h"

namespace mm {

// Where named f32 tensors come from.
class TensorSource {
 public:
  virtual ~TensorSource() = default;
  // The data of `name`, which must exist with exactly `shape` and dtype f32; otherwise an
  // error naming the tensor (and the source).
  virtual Result<const float*> f32(const std::string& name, const std::vector<int64_t>& shape) const = 0;
  // Number of tensors the source holds (to detect unexpected extra tensors).
  virtual size_t size() const = 0;
};

// In-memory tensors by name, for tests and tools.
class TensorMap : public TensorSource {
 public:
  struct Tensor {
    std::vector<int64_t> shape;
    std::vector<float> data;
  };
  std::map<std::string, Tensor> tensors;

  Result<const float*> f32(const std::string& name, const std::vector<int64_t>& shape) const override;
  size_t size() const override { return tensors.size(); }
};

// Every tensor of `config` (expected_tensors) with the same deterministic random values
// `meshmosaic-weights random --seed [--zero-extensions]` writes (random_tensor_values).
TensorMap random_tensor_map(const ModelConfig& config, uint64_t seed, bool zero_extensions = false);

struct BlockWeights {
  const float* norm_1 = nullptr;      // (C)
  const float* attn_qkv = nullptr;    // (3C, C) rows Wq | Wk | Wv, each head-major
  const float* attn_proj = nullptr;   // (C, C)
  const float* norm_cross = nullptr;  // (C)
  const float* cross_q = nullptr;     // (C, C)
  const float* cross_kv = nullptr;    // (2C, C) rows Wk | Wv
  const float* cross_out = nullptr;   // (C, C)
  const float* norm_2 = nullptr;      // (C)
  const float* mlp_w1 = nullptr;      // (I, C) gate: SiLU(w1 x)
  const float* mlp_w2 = nullptr;      // (I, C) multiplied with SiLU(w1 x)
  const float* mlp_w3 = nullptr;      // (C, I) down projection
};

struct LevelWeights {
  std::vector<BlockWeights> pre;   // n_pre blocks
  std::vector<BlockWeights> post;  // n_post blocks
  const float* down_w = nullptr;   // (C, K·C) input feature s·C + d = group element s
  const float* down_b = nullptr;   // (C)
  const float* up_w = nullptr;     // (K·C, C) output feature s·C + d → group position s
  const float* up_b = nullptr;     // (K·C)
};

struct DecoderWeights {
  const float* wte = nullptr;      // (V, C)
  const float* lm_head = nullptr;  // (V, C)
  const float* ln_f = nullptr;     // (C)
  std::vector<LevelWeights> levels;
};

struct EncoderBlockWeights {
  const float* ln_1_w = nullptr;   // (W)
  const float* ln_1_b = nullptr;   // (W)
  const float* ln_2_w = nullptr;   // (W)
  const float* ln_2_b = nullptr;   // (W)
  const float* c_qkv = nullptr;    // (3W, W) rows Wq | Wk | Wv, each head-major
  const float* c_proj_w = nullptr; // (W, W)
  const float* c_proj_b = nullptr; // (W)
  const float* fc_w = nullptr;     // (R·W, W)
  const float* fc_b = nullptr;     // (R·W)
  const float* proj_w = nullptr;   // (W, R·W)
  const float* proj_b = nullptr;   // (W)
};

struct EncoderWeights {
  const float* query = nullptr;       // (n_latents + 1, W)
  const float* input_proj_w = nullptr;  // (W, F) F = input_features
  const float* input_proj_b = nullptr;  // (W)
  // cross-attention block: queries ← points
  const float* x_ln_1_w = nullptr;    // (W) on the queries
  const float* x_ln_1_b = nullptr;
  const float* x_ln_2_w = nullptr;    // (W) on the point data
  const float* x_ln_2_b = nullptr;
  const float* x_ln_3_w = nullptr;    // (W) before the MLP
  const float* x_ln_3_b = nullptr;
  const float* x_c_q = nullptr;       // (W, W)
  const float* x_c_kv = nullptr;      // (2W, W) rows Wk | Wv, each head-major
  const float* x_c_proj_w = nullptr;  // (W, W)
  const float* x_c_proj_b = nullptr;  // (W)
  const float* x_fc_w = nullptr;      // (R·W, W)
  const float* x_fc_b = nullptr;
  const float* x_proj_w = nullptr;    // (W, R·W)
  const float* x_proj_b = nullptr;
  std::vector<EncoderBlockWeights> blocks;  // n_layers self-attention blocks
  const float* ln_post_w = nullptr;   // (W)
  const float* ln_post_b = nullptr;
  // DeepMesh's projections to the decoder width
  const float* cond_head_proj_w = nullptr;  // (D, W) token 0
  const float* cond_head_proj_b = nullptr;  // (D)
  const float* cond_proj_w = nullptr;       // (D, W) tokens 1 … n_latents
  const float* cond_proj_b = nullptr;       // (D)
  const float* linear_w = nullptr;          // (C, D)
  const float* linear_b = nullptr;          // (C)
  const float* norm_w = nullptr;            // (C) LayerNorm
  const float* norm_b = nullptr;            // (C)
};

// MeshMosaic additions (meshmosaic.md §3); null when the config's flag is off.
struct ExtensionWeights {
  const float* global_w = nullptr;     // (C, C) global_condition.proj
  const float* global_b = nullptr;     // (C)
  const float* gru_w_ih = nullptr;     // (3H, C) rows W_ir | W_iz | W_in (PyTorch gate order)
  const float* gru_w_hh = nullptr;     // (3H, H) rows W_hr | W_hz | W_hn
  const float* gru_b_ih = nullptr;     // (3H)
  const float* gru_b_hh = nullptr;     // (3H)
  const float* gru_proj_w = nullptr;   // (C, H) boundary_gru.proj
  const float* gru_proj_b = nullptr;   // (C)
};

struct ModelWeights {
  DecoderWeights decoder;
  EncoderWeights encoder;
  ExtensionWeights extensions;
};

// Binds every tensor of `config`. Errors name the tensor: missing, wrong shape, not f32, or a
// source holding tensors the config does not use (its config does not match its tensors).
Result<ModelWeights> bind_weights(const ModelConfig& config, const TensorSource& source);

}  // namespace mm
