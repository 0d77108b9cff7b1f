#include "meshmosaic/model/model_weights.h"

#include <cmath>

#include "meshmosaic/weights/writer.h"

namespace mm {

namespace {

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

BlockWeights bind_block(Binder& b, const std::string& p, int64_t C, int64_t I) {
  BlockWeights w;
  w.norm_1 = b.vector(p + ".norm_1.weight", C);
  w.attn_qkv = b.matrix(p + ".attn.attn.weight", 3 * C, C);
  w.attn_proj = b.matrix(p + ".attn.proj.weight", C, C);
  w.norm_2 = b.vector(p + ".norm_2.weight", C);
  w.mlp_w1 = b.matrix(p + ".mlp.swiglu.w1.weight", I, C);
  w.mlp_w2 = b.matrix(p + ".mlp.swiglu.w2.weight", I, C);
  w.mlp_w3 = b.matrix(p + ".mlp.swiglu.w3.weight", C, I);
  w.cross_q = b.matrix(p + ".cross_attn.q_proj.weight", C, C);
  w.cross_kv = b.matrix(p + ".cross_attn.kv_proj.weight", 2 * C, C);
  w.cross_out = b.matrix(p + ".cross_attn.out_proj.weight", C, C);
  w.norm_cross = b.vector(p + ".norm_cross.weight", C);
  return w;
}

}  // namespace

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

TensorMap random_tensor_map(const ModelConfig& config, uint64_t seed, bool zero_extensions) {
  TensorMap map;
  RandomInit init;
  init.seed = seed;
  init.zero_extensions = zero_extensions;
  for (const TensorSpec& s : expected_tensors(config)) {
    TensorMap::Tensor tensor;
    tensor.shape = s.shape;
    tensor.data.resize(static_cast<size_t>(s.numel()));
    random_tensor_values(config, init, s, tensor.data.data());
    map.tensors.emplace(s.name, std::move(tensor));
  }
  return map;
}

Result<ModelWeights> bind_weights(const ModelConfig& config, const TensorSource& source) {
  MM_RETURN_IF_ERROR(validate_config(config));
  const DecoderConfig& d = config.decoder;
  const EncoderConfig& e = config.encoder;
  const int64_t C = d.n_embd, I = d.intermediate_size, V = d.vocab_size;
  const int64_t W = e.width, R = int64_t(e.mlp_ratio) * e.width, D = e.cond_dim;
  Binder b(source);
  ModelWeights w;

  w.decoder.wte = b.matrix("transformer.wte.weight", V, C);
  w.decoder.lm_head = b.matrix("lm_head.weight", V, C);
  w.decoder.ln_f = b.vector("transformer.ln_f.weight", C);
  for (int l = 0; l < config.n_levels(); ++l) {
    const HourglassLevel& lv = d.levels[l];
    const std::string hp = hourglass_prefix(l);
    LevelWeights level;
    for (int i = 0; i < lv.n_pre; ++i) level.pre.push_back(bind_block(b, hp + ".pre_layer." + std::to_string(i), C, I));
    for (int i = 0; i < lv.n_post; ++i) level.post.push_back(bind_block(b, hp + ".post_layer." + std::to_string(i), C, I));
    if (l + 1 < config.n_levels()) {
      const int64_t K = lv.shorten;
      level.down_w = b.matrix(hp + ".downsample.proj.weight", C, K * C);
      level.down_b = b.vector(hp + ".downsample.proj.bias", C);
      level.up_w = b.matrix(hp + ".upsample.proj.weight", K * C, C);
      level.up_b = b.vector(hp + ".upsample.proj.bias", K * C);
    }
    w.decoder.levels.push_back(std::move(level));
  }

  const std::string ep = kEncoderPrefix;
  EncoderWeights& en = w.encoder;
  en.query = b.matrix(ep + ".query", int64_t(e.n_latents) + 1, W);
  en.input_proj_w = b.matrix(ep + ".input_proj.weight", W, e.input_features());
  en.input_proj_b = b.vector(ep + ".input_proj.bias", W);
  const std::string xp = ep + ".cross_attn";
  en.x_ln_1_w = b.vector(xp + ".ln_1.weight", W);
  en.x_ln_1_b = b.vector(xp + ".ln_1.bias", W);
  en.x_ln_2_w = b.vector(xp + ".ln_2.weight", W);
  en.x_ln_2_b = b.vector(xp + ".ln_2.bias", W);
  en.x_ln_3_w = b.vector(xp + ".ln_3.weight", W);
  en.x_ln_3_b = b.vector(xp + ".ln_3.bias", W);
  en.x_c_q = b.matrix(xp + ".attn.c_q.weight", W, W);
  en.x_c_kv = b.matrix(xp + ".attn.c_kv.weight", 2 * W, W);
  en.x_c_proj_w = b.matrix(xp + ".attn.c_proj.weight", W, W);
  en.x_c_proj_b = b.vector(xp + ".attn.c_proj.bias", W);
  en.x_fc_w = b.matrix(xp + ".mlp.c_fc.weight", R, W);
  en.x_fc_b = b.vector(xp + ".mlp.c_fc.bias", R);
  en.x_proj_w = b.matrix(xp + ".mlp.c_proj.weight", W, R);
  en.x_proj_b = b.vector(xp + ".mlp.c_proj.bias", W);
  for (int i = 0; i < e.n_layers; ++i) {
    const std::string p = ep + ".self_attn.resblocks." + std::to_string(i);
    EncoderBlockWeights blk;
    blk.ln_1_w = b.vector(p + ".ln_1.weight", W);
    blk.ln_1_b = b.vector(p + ".ln_1.bias", W);
    blk.ln_2_w = b.vector(p + ".ln_2.weight", W);
    blk.ln_2_b = b.vector(p + ".ln_2.bias", W);
    blk.c_qkv = b.matrix(p + ".attn.c_qkv.weight", 3 * W, W);
    blk.c_proj_w = b.matrix(p + ".attn.c_proj.weight", W, W);
    blk.c_proj_b = b.vector(p + ".attn.c_proj.bias", W);
    blk.fc_w = b.matrix(p + ".mlp.c_fc.weight", R, W);
    blk.fc_b = b.vector(p + ".mlp.c_fc.bias", R);
    blk.proj_w = b.matrix(p + ".mlp.c_proj.weight", W, R);
    blk.proj_b = b.vector(p + ".mlp.c_proj.bias", W);
    en.blocks.push_back(blk);
  }
  en.ln_post_w = b.vector(ep + ".ln_post.weight", W);
  en.ln_post_b = b.vector(ep + ".ln_post.bias", W);
  en.cond_head_proj_w = b.matrix("conditioner.cond_head_proj.weight", D, W);
  en.cond_head_proj_b = b.vector("conditioner.cond_head_proj.bias", D);
  en.cond_proj_w = b.matrix("conditioner.cond_proj.weight", D, W);
  en.cond_proj_b = b.vector("conditioner.cond_proj.bias", D);
  en.linear_w = b.matrix("linear.weight", C, D);
  en.linear_b = b.vector("linear.bias", C);
  en.norm_w = b.vector("norm.weight", C);
  en.norm_b = b.vector("norm.bias", C);
  const ExtensionsConfig& xc = config.extensions;
  ExtensionWeights& x = w.extensions;
  if (xc.global_condition) {
    x.global_w = b.matrix("global_condition.proj.weight", C, C);
    x.global_b = b.vector("global_condition.proj.bias", C);
  }
  if (xc.boundary_gru) {
    const int64_t H = xc.gru_hidden;
    x.gru_w_ih = b.matrix("boundary_gru.gru.weight_ih_l0", 3 * H, C);
    x.gru_w_hh = b.matrix("boundary_gru.gru.weight_hh_l0", 3 * H, H);
    x.gru_b_ih = b.vector("boundary_gru.gru.bias_ih_l0", 3 * H);
    x.gru_b_hh = b.vector("boundary_gru.gru.bias_hh_l0", 3 * H);
    x.gru_proj_w = b.matrix("boundary_gru.proj.weight", C, H);
    x.gru_proj_b = b.vector("boundary_gru.proj.bias", C);
  }
  MM_RETURN_IF_ERROR(b.status());

  if (source.size() != b.n_bound()) {
    return model_error("holds " + std::to_string(source.size()) + " tensors, the config uses " +
                       std::to_string(b.n_bound()));
  }
  return w;
}

}  // namespace mm
