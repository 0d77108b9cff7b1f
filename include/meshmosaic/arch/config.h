// The architecture of a model, as the .mmw header describes it. Weights, State and the engine
// all read this one struct. Its JSON keys, their types, required/optional and simple ranges are
// one table (src/arch/config_schema.h) that reading, writing and validation walk; the presets are
// in config_presets.cpp, the checks in config_validate.cpp, the JSON mapping in config_json.cpp;
// arch/tensors.h has the tensors an architecture has.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "meshmosaic/core/status.h"

namespace mm {

// One hourglass level. Levels are listed outer (token rate) to inner. Every level but the
// innermost has pre-blocks, a down/up sampling by `shorten` around the next level, and
// post-blocks; the innermost has only `n_pre` blocks (n_post = 0, shorten = 0).
struct HourglassLevel {
  int n_pre = 0;
  int n_post = 0;
  int shorten = 0;
  bool operator==(const HourglassLevel&) const = default;
};

struct DecoderConfig {
  int n_embd = 1280;               // C
  int n_head = 10;
  int head_size = 128;             // n_embd / n_head
  int intermediate_size = 5120;    // SwiGLU hidden width
  int vocab_size = 4738;
  std::vector<HourglassLevel> levels = {{4, 4, 3}, {4, 4, 3}, {5, 0, 0}};
  float rope_base = 10000.0f;
  bool rope_bf16 = true;           // round the cos/sin tables to bfloat16, as DeepMesh does
  float norm_eps = 1e-5f;          // RMSNorm eps of the decoder
  int window = 9000;               // KV window at level 0 (levels below: ceil(window / 3^l))
  int slide = 4500;                // rebuild every `slide` tokens past the first window
  bool operator==(const DecoderConfig&) const = default;
};

// Michelangelo point-cloud encoder plus DeepMesh's projections to the decoder width.
struct EncoderConfig {
  int width = 768;
  int n_head = 12;
  int n_latents = 256;             // queries = n_latents + 1
  int n_layers = 8;                // self-attention blocks after the cross-attention block
  int n_freqs = 8;                 // Fourier frequencies 2^0 .. 2^(n_freqs-1)
  bool include_pi = false;
  int point_feats = 3;             // normals after xyz: input features = 3 + 6*n_freqs + point_feats
  int mlp_ratio = 4;               // MLP hidden = mlp_ratio * width
  float norm_eps = 1e-5f;          // LayerNorm eps
  int cond_dim = 1024;             // cond_head_proj / cond_proj output; `linear` maps it to n_embd
  int n_points = 16384;            // points per cloud the model expects
  int input_features() const { return 3 + 6 * n_freqs + point_feats; }
  bool operator==(const EncoderConfig&) const = default;
};

// MeshMosaic additions; all off for a converted DeepMesh checkpoint.
struct ExtensionsConfig {
  bool global_condition = false;   // encoder on the global cloud + Linear C->C, 257 more tokens
  bool boundary_gru = false;       // GRU over boundary-token embeddings, Linear H->C, 1 token
  int gru_hidden = 0;              // H
  bool boundary_prefix = false;    // boundary tokens prepended to the prompt before BOS
  int max_boundary_faces = 512;
  std::string global_frame = "shape";  // "shape" or "patch": frame of the global point cloud
  bool operator==(const ExtensionsConfig&) const = default;
};

// Token ids (DeepMesh vocabulary).
struct VocabConfig {
  int n_patch = 64;                // 4^3 L1 cells
  int n_block = 512;               // 8^3 L2 cells
  int n_offset = 4096;             // 16^3 voxels
  int bos = 4736;
  int eos = 4737;
  int quant_levels = 512;
  // Swap x and z of decoded coordinates, as DeepMesh's sample.py does (spec A.10): true for
  // converted DeepMesh checkpoints, false for models trained on our tokenizer's own frame.
  bool decode_swap_xz = false;
  bool operator==(const VocabConfig&) const = default;
};

struct ModelConfig {
  std::string architecture = "meshmosaic-hourglass";
  DecoderConfig decoder;
  EncoderConfig encoder;
  ExtensionsConfig extensions;
  VocabConfig vocab;

  // Length of the cross-attention context: 257 local (+257 global) (+1 GRU).
  int context_tokens() const {
    const int n_cond = encoder.n_latents + 1;
    return n_cond + (extensions.global_condition ? n_cond : 0) + (extensions.boundary_gru ? 1 : 0);
  }
  int n_levels() const { return static_cast<int>(decoder.levels.size()); }
  // Decoder blocks over all levels (21 for DeepMesh).
  int n_blocks() const {
    int n = 0;
    for (const HourglassLevel& lv : decoder.levels) n += lv.n_pre + lv.n_post;
    return n;
  }
  bool operator==(const ModelConfig&) const = default;
};

// ---- presets --------------------------------------------------------------------------------

// "tiny" (< 1 MB in f32, for unit tests: window 90 / slide 45), "small" (a few million
// parameters), "deepmesh-0.5b" (exactly DeepMesh's shapes). Extensions are off in every preset.
std::vector<std::string> preset_names();
Result<ModelConfig> preset_config(std::string_view name);

// The GRU width used when an extension is switched on without an explicit size: n_embd / 2.
int default_gru_hidden(const ModelConfig& config);

// Switches extensions on from a comma-separated list of "gru", "global", "prefix" (or "none" /
// empty for none; order and repeats do not matter). `gru_hidden` 0 means default_gru_hidden().
// Error (usage) names an unknown item.
Status enable_extensions(ModelConfig& config, std::string_view list, int gru_hidden = 0);

// ---- validation ----------------------------------------------------------------------------

// Checks every size for consistency (n_embd = n_head * head_size, even head sizes for RoPE,
// hourglass shape, window/slide multiples of the total shortening, vocabulary layout, extension
// sizes) and against generous upper bounds, so that nothing downstream allocates from an absurd
// value. The message names the offending field, e.g. "decoder.head_size: 127 must be even".
Status validate_config(const ModelConfig& config);

// A ModelConfig that has passed validate_config. Only make() builds one (config_from_json returns
// one too, through make()), so whatever takes a ValidConfig (bind_weights, Model::create,
// write_weights, Weights::config()) relies on it without checking again: loading a model file
// validates its config exactly once, in config_from_json. Read it like a const ModelConfig.
class ValidConfig {
 public:
  static Result<ValidConfig> make(ModelConfig config);

  const ModelConfig& get() const { return config_; }
  const ModelConfig* operator->() const { return &config_; }
  operator const ModelConfig&() const { return config_; }  // NOLINT: read-only use anywhere

 private:
  explicit ValidConfig(ModelConfig config) : config_(std::move(config)) {}
  ModelConfig config_;
};

// ---- JSON mapping (the "config" object of the .mmw header, see weights-format/SPEC.md) -----

void config_to_json(const ModelConfig& config, nlohmann::json& out);
std::string config_to_json_text(const ModelConfig& config, int indent = 2);
// Reads and validates. Required keys missing or of the wrong type are errors naming the key;
// unknown keys are ignored (newer writers may add some); the optional "extensions" keys default
// to off.
Result<ValidConfig> config_from_json(const nlohmann::json& in);
Result<ValidConfig> config_from_json_text(std::string_view text);

}  // namespace mm
