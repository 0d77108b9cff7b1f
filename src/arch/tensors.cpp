#include "meshmosaic/arch/tensors.h"

#include <utility>

namespace mm {

const char* const kEncoderPrefix = "conditioner.point_encoder.model.shape_model.encoder";

const char* tensor_role_name(TensorRole role) {
  switch (role) {
    case TensorRole::embedding: return "embedding";
    case TensorRole::linear: return "linear";
    case TensorRole::residual_out: return "residual_out";
    case TensorRole::lm_head: return "lm_head";
    case TensorRole::bias: return "bias";
    case TensorRole::norm_weight: return "norm_weight";
    case TensorRole::norm_bias: return "norm_bias";
    case TensorRole::latent_query: return "latent_query";
    case TensorRole::gru_weight: return "gru_weight";
    case TensorRole::gru_bias: return "gru_bias";
    case TensorRole::extension_out: return "extension_out";
    case TensorRole::extension_out_bias: return "extension_out_bias";
  }
  return "unknown";
}

int64_t TensorSpec::numel() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

std::string hourglass_prefix(int level) {
  std::string p = "transformer.h";
  for (int l = 0; l < level; ++l) p += ".hourglass";
  return p;
}

std::string decoder_block_prefix(int level, bool post, int index) {
  return hourglass_prefix(level) + (post ? ".post_layer." : ".pre_layer.") + std::to_string(index);
}

namespace {

using Visit = std::function<void(const TensorSpec&, TensorSlot)>;

// Emits the table's entries in order.
class Table {
 public:
  explicit Table(const Visit& visit) : visit_(visit) {}
  void matrix(std::string name, int64_t rows, int64_t cols, TensorRole role, kernels::Matrix& slot) {
    visit_(TensorSpec{std::move(name), {rows, cols}, role}, TensorSlot{&slot, nullptr});
  }
  void vector(std::string name, int64_t n, TensorRole role, const float*& slot) {
    visit_(TensorSpec{std::move(name), {n}, role}, TensorSlot{nullptr, &slot});
  }
  void layer_norm(const std::string& p, int64_t n, const float*& w, const float*& b) {
    vector(p + ".weight", n, TensorRole::norm_weight, w);
    vector(p + ".bias", n, TensorRole::norm_bias, b);
  }

 private:
  const Visit& visit_;
};

void decoder_block(Table& t, const ModelConfig& c, const std::string& p, BlockWeights& w) {
  const int64_t C = c.decoder.n_embd, I = c.decoder.intermediate_size;
  t.vector(p + ".norm_1.weight", C, TensorRole::norm_weight, w.norm_1);
  t.matrix(p + ".attn.attn.weight", 3 * C, C, TensorRole::linear, w.attn_qkv);  // rows: q | k | v blocks
  t.matrix(p + ".attn.proj.weight", C, C, TensorRole::residual_out, w.attn_proj);
  t.vector(p + ".norm_2.weight", C, TensorRole::norm_weight, w.norm_2);
  t.matrix(p + ".mlp.swiglu.w1.weight", I, C, TensorRole::linear, w.mlp_w1);        // gate (SiLU)
  t.matrix(p + ".mlp.swiglu.w2.weight", I, C, TensorRole::linear, w.mlp_w2);        // multiplied with SiLU(w1 x)
  t.matrix(p + ".mlp.swiglu.w3.weight", C, I, TensorRole::residual_out, w.mlp_w3);  // down projection
  t.matrix(p + ".cross_attn.q_proj.weight", C, C, TensorRole::linear, w.cross_q);
  t.matrix(p + ".cross_attn.kv_proj.weight", 2 * C, C, TensorRole::linear, w.cross_kv);  // rows: k | v blocks
  t.matrix(p + ".cross_attn.out_proj.weight", C, C, TensorRole::residual_out, w.cross_out);
  t.vector(p + ".norm_cross.weight", C, TensorRole::norm_weight, w.norm_cross);
}

// Level l's pre-blocks, its down/up sampling around the next level (recursively), post-blocks.
void level(Table& t, const ModelConfig& c, int l, std::vector<LevelWeights>& levels) {
  const HourglassLevel& lv = c.decoder.levels[size_t(l)];
  LevelWeights& w = levels[size_t(l)];
  for (int i = 0; i < lv.n_pre; ++i) decoder_block(t, c, decoder_block_prefix(l, false, i), w.pre[size_t(i)]);
  if (l + 1 < c.n_levels()) {
    const int64_t C = c.decoder.n_embd, K = lv.shorten;
    const std::string hp = hourglass_prefix(l);
    t.matrix(hp + ".downsample.proj.weight", C, K * C, TensorRole::linear, w.down_w);
    t.vector(hp + ".downsample.proj.bias", C, TensorRole::bias, w.down_b);
    t.matrix(hp + ".upsample.proj.weight", K * C, C, TensorRole::residual_out, w.up_w);
    t.vector(hp + ".upsample.proj.bias", K * C, TensorRole::bias, w.up_b);
    level(t, c, l + 1, levels);
    for (int i = 0; i < lv.n_post; ++i) decoder_block(t, c, decoder_block_prefix(l, true, i), w.post[size_t(i)]);
  }
}

void encoder_mlp(Table& t, const std::string& p, int64_t W, int64_t hidden, kernels::Matrix& fc_w, const float*& fc_b,
                 kernels::Matrix& proj_w, const float*& proj_b) {
  t.matrix(p + ".mlp.c_fc.weight", hidden, W, TensorRole::linear, fc_w);
  t.vector(p + ".mlp.c_fc.bias", hidden, TensorRole::bias, fc_b);
  t.matrix(p + ".mlp.c_proj.weight", W, hidden, TensorRole::residual_out, proj_w);
  t.vector(p + ".mlp.c_proj.bias", W, TensorRole::bias, proj_b);
}

void encoder(Table& t, const ModelConfig& c, EncoderWeights& w) {
  const EncoderConfig& e = c.encoder;
  const int64_t W = e.width, hidden = int64_t(e.mlp_ratio) * W;
  const std::string p = kEncoderPrefix;
  t.matrix(p + ".query", e.n_latents + 1, W, TensorRole::latent_query, w.query);
  t.matrix(p + ".input_proj.weight", W, e.input_features(), TensorRole::linear, w.input_proj_w);
  t.vector(p + ".input_proj.bias", W, TensorRole::bias, w.input_proj_b);
  const std::string x = p + ".cross_attn";
  t.matrix(x + ".attn.c_q.weight", W, W, TensorRole::linear, w.x_c_q);
  t.matrix(x + ".attn.c_kv.weight", 2 * W, W, TensorRole::linear, w.x_c_kv);  // rows: k | v blocks (re-laid)
  t.matrix(x + ".attn.c_proj.weight", W, W, TensorRole::residual_out, w.x_c_proj_w);
  t.vector(x + ".attn.c_proj.bias", W, TensorRole::bias, w.x_c_proj_b);
  t.layer_norm(x + ".ln_1", W, w.x_ln_1_w, w.x_ln_1_b);
  t.layer_norm(x + ".ln_2", W, w.x_ln_2_w, w.x_ln_2_b);
  encoder_mlp(t, x, W, hidden, w.x_fc_w, w.x_fc_b, w.x_proj_w, w.x_proj_b);
  t.layer_norm(x + ".ln_3", W, w.x_ln_3_w, w.x_ln_3_b);
  for (int i = 0; i < e.n_layers; ++i) {
    const std::string b = p + ".self_attn.resblocks." + std::to_string(i);
    EncoderBlockWeights& bw = w.blocks[size_t(i)];
    t.matrix(b + ".attn.c_qkv.weight", 3 * W, W, TensorRole::linear, bw.c_qkv);  // rows: q | k | v blocks (re-laid)
    t.matrix(b + ".attn.c_proj.weight", W, W, TensorRole::residual_out, bw.c_proj_w);
    t.vector(b + ".attn.c_proj.bias", W, TensorRole::bias, bw.c_proj_b);
    t.layer_norm(b + ".ln_1", W, bw.ln_1_w, bw.ln_1_b);
    encoder_mlp(t, b, W, hidden, bw.fc_w, bw.fc_b, bw.proj_w, bw.proj_b);
    t.layer_norm(b + ".ln_2", W, bw.ln_2_w, bw.ln_2_b);
  }
  t.layer_norm(p + ".ln_post", W, w.ln_post_w, w.ln_post_b);
  // DeepMesh's projections of the latents to the decoder width.
  const int64_t C = c.decoder.n_embd, D = e.cond_dim;
  t.matrix("conditioner.cond_head_proj.weight", D, W, TensorRole::linear, w.cond_head_proj_w);
  t.vector("conditioner.cond_head_proj.bias", D, TensorRole::bias, w.cond_head_proj_b);
  t.matrix("conditioner.cond_proj.weight", D, W, TensorRole::linear, w.cond_proj_w);
  t.vector("conditioner.cond_proj.bias", D, TensorRole::bias, w.cond_proj_b);
  t.layer_norm("norm", C, w.norm_w, w.norm_b);
  t.matrix("linear.weight", C, D, TensorRole::linear, w.linear_w);
  t.vector("linear.bias", C, TensorRole::bias, w.linear_b);
}

void extensions(Table& t, const ModelConfig& c, ExtensionWeights& w) {
  const ExtensionsConfig& x = c.extensions;
  const int64_t C = c.decoder.n_embd;
  if (x.global_condition) {
    t.matrix("global_condition.proj.weight", C, C, TensorRole::extension_out, w.global_w);
    t.vector("global_condition.proj.bias", C, TensorRole::extension_out_bias, w.global_b);
  }
  if (x.boundary_gru) {
    const int64_t H = x.gru_hidden;
    t.matrix("boundary_gru.gru.weight_ih_l0", 3 * H, C, TensorRole::gru_weight, w.gru_w_ih);
    t.matrix("boundary_gru.gru.weight_hh_l0", 3 * H, H, TensorRole::gru_weight, w.gru_w_hh);
    t.vector("boundary_gru.gru.bias_ih_l0", 3 * H, TensorRole::gru_bias, w.gru_b_ih);
    t.vector("boundary_gru.gru.bias_hh_l0", 3 * H, TensorRole::gru_bias, w.gru_b_hh);
    t.matrix("boundary_gru.proj.weight", C, H, TensorRole::extension_out, w.gru_proj_w);
    t.vector("boundary_gru.proj.bias", C, TensorRole::extension_out_bias, w.gru_proj_b);
  }
}

std::string shape_text(const std::vector<int64_t>& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + ")";
}

// Binds tensors one by one, keeping the first error.
class Binder {
 public:
  explicit Binder(const TensorSource& source) : source_(source) {}

  kernels::Matrix matrix(const std::string& name, int64_t rows, int64_t cols) {
    return keep(source_.matrix(name, rows, cols), kernels::Matrix{});
  }
  const float* vector(const std::string& name, int64_t n) { return keep<const float*>(source_.vector(name, n), nullptr); }
  const Status& status() const { return status_; }
  size_t n_bound() const { return n_bound_; }

 private:
  template <class T>
  T keep(Result<T> r, T none) {
    ++n_bound_;
    if (!status_.ok()) return none;
    if (!r.ok()) {
      status_ = r.status();
      return none;
    }
    return *r;
  }

  const TensorSource& source_;
  Status status_;
  size_t n_bound_ = 0;
};

}  // namespace

void visit_tensors(const ModelConfig& c, ModelWeights& w, const Visit& visit) {
  w.decoder.levels.assign(size_t(c.n_levels()), LevelWeights{});
  for (int l = 0; l < c.n_levels(); ++l) {
    w.decoder.levels[size_t(l)].pre.resize(size_t(c.decoder.levels[size_t(l)].n_pre));
    w.decoder.levels[size_t(l)].post.resize(size_t(c.decoder.levels[size_t(l)].n_post));
  }
  w.encoder.blocks.assign(size_t(c.encoder.n_layers), EncoderBlockWeights{});
  Table t(visit);
  const int64_t C = c.decoder.n_embd, V = c.decoder.vocab_size;
  t.matrix("lm_head.weight", V, C, TensorRole::lm_head, w.decoder.lm_head);
  t.matrix("transformer.wte.weight", V, C, TensorRole::embedding, w.decoder.wte);
  if (c.n_levels() > 0) level(t, c, 0, w.decoder.levels);
  t.vector("transformer.ln_f.weight", C, TensorRole::norm_weight, w.decoder.ln_f);
  encoder(t, c, w.encoder);
  extensions(t, c, w.extensions);
}

std::vector<TensorSpec> expected_tensors(const ModelConfig& config) {
  std::vector<TensorSpec> out;
  ModelWeights unused;
  visit_tensors(config, unused, [&](const TensorSpec& spec, TensorSlot) { out.push_back(spec); });
  return out;
}

int64_t parameter_count(const ModelConfig& config) {
  int64_t n = 0;
  for (const TensorSpec& t : expected_tensors(config)) n += t.numel();
  return n;
}

Result<kernels::Matrix> TensorMap::matrix(const std::string& name, int64_t rows, int64_t cols) const {
  MM_ASSIGN_OR_RETURN(const float* data, find(name, {rows, cols}));
  return kernels::f32_matrix(data, rows, cols);
}

Result<const float*> TensorMap::vector(const std::string& name, int64_t n) const { return find(name, {n}); }

Result<const float*> TensorMap::find(const std::string& name, const std::vector<int64_t>& shape) const {
  auto it = tensors.find(name);
  if (it == tensors.end()) return model_error("tensor '" + name + "' is missing");
  if (it->second.shape != shape) {
    return model_error("tensor '" + name + "' has shape " + shape_text(it->second.shape) + ", expected " +
                       shape_text(shape));
  }
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  if (static_cast<int64_t>(it->second.data.size()) != n) {
    return model_error("tensor '" + name + "' holds " + std::to_string(it->second.data.size()) + " values, expected " +
                       std::to_string(n));
  }
  return it->second.data.data();
}

Result<ModelWeights> bind_weights(const ValidConfig& config, const TensorSource& source) {
  Binder b(source);
  ModelWeights w;
  visit_tensors(config, w, [&](const TensorSpec& spec, TensorSlot slot) {
    if (slot.matrix) {
      *slot.matrix = b.matrix(spec.name, spec.shape[0], spec.shape[1]);
    } else {
      *slot.vector = b.vector(spec.name, spec.shape[0]);
    }
  });
  MM_RETURN_IF_ERROR(b.status());
  if (source.size() != b.n_bound()) {
    return model_error("holds " + std::to_string(source.size()) + " tensors, the config uses " +
                       std::to_string(b.n_bound()));
  }
  return w;
}

}  // namespace mm
