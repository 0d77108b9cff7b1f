// The tensors of an architecture, written once: one table (visit_tensors) gives every tensor's
// name, shape and role in file order and the view the engine keeps it in; expected_tensors (what
// a .mmw file must hold), parameter_count and bind_weights all read it.
//
// The views are read-only and bound by name from a TensorSource (the .mmw mapping, or an
// in-memory map in tests). Nothing is copied: they point into the source, which must outlive
// them. Matrices keep the dtype they are stored in (kernels::Matrix); vectors (norms, biases)
// are f32. Layouts are those of weights-format/SPEC.md §6 (the q/k/v projections are stored as
// q | k | v blocks, each head-major).
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/arch/config.h"

namespace mm {

// What a tensor is for; the random initialiser and the `info` table use it.
enum class TensorRole {
  embedding,           // (vocab, C) token embedding
  linear,              // (out, in) Linear weight whose output feeds further computation
  residual_out,        // (out, in) Linear weight whose output is added to a residual stream
  lm_head,             // (vocab, C)
  bias,                // Linear bias
  norm_weight,         // RMSNorm / LayerNorm scale
  norm_bias,           // LayerNorm shift
  latent_query,        // (n_latents + 1, width) learned encoder queries
  gru_weight,          // GRU weight_ih / weight_hh, rows in gate order r, z, n
  gru_bias,            // GRU bias_ih / bias_hh
  extension_out,       // (C, in) output projection of a MeshMosaic extension (zero in training)
  extension_out_bias,  // (C) its bias
};
const char* tensor_role_name(TensorRole role);

struct TensorSpec {
  std::string name;
  std::vector<int64_t> shape;  // outer to inner (PyTorch order); Linear weights (out, in)
  TensorRole role = TensorRole::linear;
  int64_t numel() const;
};

// Name prefix of hourglass level `level` (0 = outermost): "transformer.h", then
// "transformer.h.hourglass", "transformer.h.hourglass.hourglass", ...
std::string hourglass_prefix(int level);
// Prefix of one decoder block, e.g. "transformer.h.hourglass.post_layer.2".
std::string decoder_block_prefix(int level, bool post, int index);
// "conditioner.point_encoder.model.shape_model.encoder"
extern const char* const kEncoderPrefix;

// Where named tensors come from.
class TensorSource {
 public:
  virtual ~TensorSource() = default;
  // The 2-D tensor `name`, which must exist with exactly (rows, cols), in its stored dtype.
  virtual Result<kernels::Matrix> matrix(const std::string& name, int64_t rows, int64_t cols) const = 0;
  // The 1-D tensor `name`, which must exist with exactly n values, in f32.
  // Errors name the tensor (and the source).
  virtual Result<const float*> vector(const std::string& name, int64_t n) const = 0;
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

  Result<kernels::Matrix> matrix(const std::string& name, int64_t rows, int64_t cols) const override;
  Result<const float*> vector(const std::string& name, int64_t n) const override;
  size_t size() const override { return tensors.size(); }

 private:
  Result<const float*> find(const std::string& name, const std::vector<int64_t>& shape) const;
};

struct BlockWeights {
  const float* norm_1 = nullptr;      // (C)
  kernels::Matrix attn_qkv;    // (3C, C) rows Wq | Wk | Wv, each head-major
  kernels::Matrix attn_proj;   // (C, C)
  const float* norm_cross = nullptr;  // (C)
  kernels::Matrix cross_q;     // (C, C)
  kernels::Matrix cross_kv;    // (2C, C) rows Wk | Wv
  kernels::Matrix cross_out;   // (C, C)
  const float* norm_2 = nullptr;      // (C)
  kernels::Matrix mlp_w1;      // (I, C) gate: SiLU(w1 x)
  kernels::Matrix mlp_w2;      // (I, C) multiplied with SiLU(w1 x)
  kernels::Matrix mlp_w3;      // (C, I) down projection
};

struct LevelWeights {
  std::vector<BlockWeights> pre;   // n_pre blocks
  std::vector<BlockWeights> post;  // n_post blocks
  kernels::Matrix down_w;   // (C, K·C) input feature s·C + d = group element s
  const float* down_b = nullptr;   // (C)
  kernels::Matrix up_w;     // (K·C, C) output feature s·C + d → group position s
  const float* up_b = nullptr;     // (K·C)
};

struct DecoderWeights {
  kernels::Matrix wte;      // (V, C)
  kernels::Matrix lm_head;  // (V, C)
  const float* ln_f = nullptr;     // (C)
  std::vector<LevelWeights> levels;
};

struct EncoderBlockWeights {
  const float* ln_1_w = nullptr;   // (W)
  const float* ln_1_b = nullptr;   // (W)
  const float* ln_2_w = nullptr;   // (W)
  const float* ln_2_b = nullptr;   // (W)
  kernels::Matrix c_qkv;    // (3W, W) rows Wq | Wk | Wv, each head-major
  kernels::Matrix c_proj_w; // (W, W)
  const float* c_proj_b = nullptr; // (W)
  kernels::Matrix fc_w;     // (R·W, W)
  const float* fc_b = nullptr;     // (R·W)
  kernels::Matrix proj_w;   // (W, R·W)
  const float* proj_b = nullptr;   // (W)
};

struct EncoderWeights {
  kernels::Matrix query;       // (n_latents + 1, W)
  kernels::Matrix input_proj_w;  // (W, F) F = input_features
  const float* input_proj_b = nullptr;  // (W)
  // cross-attention block: queries ← points
  const float* x_ln_1_w = nullptr;    // (W) on the queries
  const float* x_ln_1_b = nullptr;
  const float* x_ln_2_w = nullptr;    // (W) on the point data
  const float* x_ln_2_b = nullptr;
  const float* x_ln_3_w = nullptr;    // (W) before the MLP
  const float* x_ln_3_b = nullptr;
  kernels::Matrix x_c_q;       // (W, W)
  kernels::Matrix x_c_kv;      // (2W, W) rows Wk | Wv, each head-major
  kernels::Matrix x_c_proj_w;  // (W, W)
  const float* x_c_proj_b = nullptr;  // (W)
  kernels::Matrix x_fc_w;      // (R·W, W)
  const float* x_fc_b = nullptr;
  kernels::Matrix x_proj_w;    // (W, R·W)
  const float* x_proj_b = nullptr;
  std::vector<EncoderBlockWeights> blocks;  // n_layers self-attention blocks
  const float* ln_post_w = nullptr;   // (W)
  const float* ln_post_b = nullptr;
  // DeepMesh's projections to the decoder width
  kernels::Matrix cond_head_proj_w;  // (D, W) token 0
  const float* cond_head_proj_b = nullptr;  // (D)
  kernels::Matrix cond_proj_w;       // (D, W) tokens 1 … n_latents
  const float* cond_proj_b = nullptr;       // (D)
  kernels::Matrix linear_w;          // (C, D)
  const float* linear_b = nullptr;          // (C)
  const float* norm_w = nullptr;            // (C) LayerNorm
  const float* norm_b = nullptr;            // (C)
};

// MeshMosaic additions (meshmosaic.md §3); null when the config's flag is off.
struct ExtensionWeights {
  kernels::Matrix global_w;     // (C, C) global_condition.proj
  const float* global_b = nullptr;     // (C)
  kernels::Matrix gru_w_ih;     // (3H, C) rows W_ir | W_iz | W_in (PyTorch gate order)
  kernels::Matrix gru_w_hh;     // (3H, H) rows W_hr | W_hz | W_hn
  const float* gru_b_ih = nullptr;     // (3H)
  const float* gru_b_hh = nullptr;     // (3H)
  kernels::Matrix gru_proj_w;   // (C, H) boundary_gru.proj
  const float* gru_proj_b = nullptr;   // (C)
};

struct ModelWeights {
  DecoderWeights decoder;
  EncoderWeights encoder;
  ExtensionWeights extensions;
};

// Where the engine keeps one tensor: a matrix (2-D) or a vector (1-D) of a ModelWeights.
struct TensorSlot {
  kernels::Matrix* matrix = nullptr;
  const float** vector = nullptr;
};

// The table: calls `visit` for every tensor a model with this (valid) config has, in file order
// (DeepMesh's used tensors, key names as in its checkpoint, then the extension tensors whose
// flags are on), with its slot in `weights` (whose level and block lists it sizes first).
void visit_tensors(const ModelConfig& config, ModelWeights& weights,
                   const std::function<void(const TensorSpec&, TensorSlot)>& visit);

std::vector<TensorSpec> expected_tensors(const ModelConfig& config);
int64_t parameter_count(const ModelConfig& config);

// Binds every tensor of `config`. Errors name the tensor: missing, wrong shape, a vector not in
// f32, or a source holding tensors the config does not use (its config does not match its tensors).
Result<ModelWeights> bind_weights(const ValidConfig& config, const TensorSource& source);

}  // namespace mm
