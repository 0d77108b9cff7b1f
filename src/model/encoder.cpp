#include "meshmosaic/model/encoder.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "meshmosaic/kernels/kernels.h"

namespace mm {

namespace k = kernels;

namespace {

// The top-level `norm` is a default nn.LayerNorm (deepmesh-model.md §2.1).
constexpr float kConditionNormEps = 1e-5f;

// feat (n, F) = [xyz, sin(xyz_c · f_j) c-major, cos(...), point features], f_j = 2^j (· π).
void fourier_features(const EncoderConfig& e, const float* points, int64_t n, float* feat, int nt) {
  const int in_dim = 3 + e.point_feats;
  const int F = e.input_features();
  const int nf = e.n_freqs;
  std::vector<float> freq(static_cast<size_t>(nf));
  for (int j = 0; j < nf; ++j) {
    freq[j] = static_cast<float>(std::ldexp(1.0, j) * (e.include_pi ? M_PI : 1.0));
  }
#pragma omp parallel for num_threads(nt) schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    const float* p = points + i * in_dim;
    float* f = feat + i * F;
    for (int c = 0; c < 3; ++c) f[c] = p[c];
    for (int c = 0; c < 3; ++c) {
      for (int j = 0; j < nf; ++j) {
        const float a = p[c] * freq[j];
        f[3 + c * nf + j] = std::sin(a);
        f[3 + 3 * nf + c * nf + j] = std::cos(a);
      }
    }
    for (int c = 0; c < e.point_feats; ++c) f[3 + 6 * nf + c] = p[3 + c];
  }
}

// x (q, W) += MLP(LayerNorm(x)): c_fc, exact GELU, c_proj.
void residual_mlp(const float* ln_w, const float* ln_b, const k::Matrix& fc_w, const float* fc_b, const k::Matrix& pr_w,
                  const float* pr_b, float eps, float* x, float* a, float* h, int q, int W, int R, int nt) {
  k::layernorm(x, ln_w, ln_b, a, q, W, eps, nt);
  k::linear(a, W, fc_w, fc_b, h, R, q, nt);
  k::gelu(h, int64_t(q) * R);
  k::linear(h, R, pr_w, pr_b, x, W, q, nt, true);
}

}  // namespace

Result<std::vector<float>> encode_points(const Model& model, const float* points, int64_t n_points, int n_threads) {
  const EncoderConfig& e = model.config().encoder;
  const EncoderWeights& w = model.weights().encoder;
  const int nt = std::max(1, n_threads);
  const int in_dim = 3 + e.point_feats;
  if (n_points < 1) return input_error("the point cloud is empty");
  if (n_points > (int64_t(1) << 24)) return input_error("too many points: " + std::to_string(n_points));
  for (int64_t i = 0; i < n_points * in_dim; ++i) {
    if (!std::isfinite(points[i])) {
      return input_error("point " + std::to_string(i / in_dim) + " has a non-finite value");
    }
  }
  const int W = e.width, nh = e.n_head, dh = W / nh, Q = e.n_latents + 1, R = e.mlp_ratio * e.width;
  const int F = e.input_features();
  const float eps = e.norm_eps;
  const int n = static_cast<int>(n_points);

  std::vector<float> feat(size_t(n) * F);       // (n, F)
  std::vector<float> data(size_t(n) * W);       // (n, W)
  std::vector<float> kv(size_t(n) * 2 * W);     // (n, 2W) k | v
  std::vector<float> x(size_t(Q) * W);          // (Q, W)
  std::vector<float> a(size_t(Q) * W);          // (Q, W)
  std::vector<float> qkv(size_t(Q) * 3 * W);    // (Q, 3W)
  std::vector<float> att(size_t(Q) * W);        // (Q, W)
  std::vector<float> h(size_t(Q) * R);          // (Q, R)

  for (int i = 0; i < Q; ++i) k::row_to_f32(w.query, i, x.data() + int64_t(i) * W);
  fourier_features(e, points, n_points, feat.data(), nt);
  k::linear(feat.data(), F, w.input_proj_w, w.input_proj_b, data.data(), W, n, nt);
  feat = {};

  // Cross-attention block: the latent queries read all points.
  k::layernorm(data.data(), w.x_ln_2_w, w.x_ln_2_b, data.data(), n, W, eps, nt);
  k::linear(data.data(), W, w.x_c_kv, nullptr, kv.data(), 2 * W, n, nt);
  data = {};
  k::layernorm(x.data(), w.x_ln_1_w, w.x_ln_1_b, a.data(), Q, W, eps, nt);
  k::linear(a.data(), W, w.x_c_q, nullptr, qkv.data(), W, Q, nt);
  // q and k are each scaled by 1/sqrt(sqrt(dh)) in the reference; in f32 that is 1/sqrt(dh) on the scores.
  k::AttentionArgs args;
  args.n_q = Q;
  args.n_kv = n;
  args.n_head = nh;
  args.head_dim = dh;
  args.scale = 1.0f / std::sqrt(float(dh));
  args.q = qkv.data();
  args.q_row = W;
  args.q_head = dh;
  args.k = kv.data();
  args.k_row = 2 * W;
  args.k_head = dh;
  args.v = kv.data() + W;
  args.v_row = 2 * W;
  args.v_head = dh;
  args.out = att.data();
  args.out_row = W;
  args.out_head = dh;
  k::attention(args, nt);
  kv = {};
  k::linear(att.data(), W, w.x_c_proj_w, w.x_c_proj_b, x.data(), W, Q, nt, true);
  residual_mlp(w.x_ln_3_w, w.x_ln_3_b, w.x_fc_w, w.x_fc_b, w.x_proj_w, w.x_proj_b, eps, x.data(), a.data(), h.data(),
               Q, W, R, nt);

  // Self-attention blocks over the latents (no mask).
  for (const EncoderBlockWeights& b : w.blocks) {
    k::layernorm(x.data(), b.ln_1_w, b.ln_1_b, a.data(), Q, W, eps, nt);
    k::linear(a.data(), W, b.c_qkv, nullptr, qkv.data(), 3 * W, Q, nt);
    args.n_kv = Q;
    args.q = qkv.data();
    args.q_row = 3 * W;
    args.k = qkv.data() + W;
    args.k_row = 3 * W;
    args.v = qkv.data() + 2 * W;
    args.v_row = 3 * W;
    k::attention(args, nt);
    k::linear(att.data(), W, b.c_proj_w, b.c_proj_b, x.data(), W, Q, nt, true);
    residual_mlp(b.ln_2_w, b.ln_2_b, b.fc_w, b.fc_b, b.proj_w, b.proj_b, eps, x.data(), a.data(), h.data(), Q, W, R,
                 nt);
  }
  k::layernorm(x.data(), w.ln_post_w, w.ln_post_b, x.data(), Q, W, eps, nt);
  return x;
}

Condition project_condition(const Model& model, const float* latents, int n_threads) {
  const ModelConfig& c = model.config();
  const EncoderWeights& w = model.weights().encoder;
  const int nt = std::max(1, n_threads);
  const int W = c.encoder.width, D = c.encoder.cond_dim, C = c.decoder.n_embd, Q = c.encoder.n_latents + 1;
  std::vector<float> proj(size_t(Q) * D);  // (Q, D)
  k::linear(latents, W, w.cond_head_proj_w, w.cond_head_proj_b, proj.data(), D, 1, nt);
  k::linear(latents + W, W, w.cond_proj_w, w.cond_proj_b, proj.data() + D, D, Q - 1, nt);
  Condition cond;
  cond.n_tokens = Q;
  cond.n_embd = C;
  cond.data.resize(size_t(Q) * C);  // (Q, C)
  k::linear(proj.data(), D, w.linear_w, w.linear_b, cond.data.data(), C, Q, nt);
  k::layernorm(cond.data.data(), w.norm_w, w.norm_b, cond.data.data(), Q, C, kConditionNormEps, nt);
  return cond;
}

Result<Condition> encode_condition(const Model& model, const float* points, int64_t n_points, int n_threads) {
  MM_ASSIGN_OR_RETURN(std::vector<float> latents, encode_points(model, points, n_points, n_threads));
  return project_condition(model, latents.data(), n_threads);
}

Result<Condition> encode_global_condition(const Model& model, const float* points, int64_t n_points, int n_threads) {
  const ModelConfig& c = model.config();
  const ExtensionWeights& w = model.weights().extensions;
  if (!c.extensions.global_condition || !w.global_w) {
    return model_error("the model has no global condition (extensions.global_condition is off)");
  }
  MM_ASSIGN_OR_RETURN(Condition local, encode_condition(model, points, n_points, n_threads));
  const int C = c.decoder.n_embd;
  Condition out;
  out.n_tokens = local.n_tokens;
  out.n_embd = C;
  out.data.resize(local.data.size());  // (n_latents + 1, C)
  k::linear(local.data.data(), C, w.global_w, w.global_b, out.data.data(), C, local.n_tokens, std::max(1, n_threads));
  return out;
}

Result<std::vector<float>> boundary_gru_token(const Model& model, std::span<const int32_t> tokens, int n_threads) {
  const ModelConfig& c = model.config();
  const ExtensionWeights& w = model.weights().extensions;
  if (!c.extensions.boundary_gru || !w.gru_w_ih) {
    return model_error("the model has no boundary GRU (extensions.boundary_gru is off)");
  }
  const int nt = std::max(1, n_threads);
  const int C = c.decoder.n_embd, H = c.extensions.gru_hidden, V = c.decoder.vocab_size;
  const int32_t eos = c.vocab.eos;
  // No boundary: a placeholder sequence of one EOS (decision, meshmosaic.md §3.3).
  const std::span<const int32_t> ids = tokens.empty() ? std::span<const int32_t>(&eos, 1) : tokens;
  if (ids.size() > size_t(1) << 24) return input_error("the boundary has too many tokens");
  const int T = static_cast<int>(ids.size());
  std::vector<float> x(size_t(T) * C);  // (T, C) embeddings
  const k::Matrix& wte = model.weights().decoder.wte;
  for (int t = 0; t < T; ++t) {
    if (ids[t] < 0 || ids[t] >= V) {
      return input_error("boundary token " + std::to_string(t) + " (" + std::to_string(ids[t]) +
                         ") is outside the vocabulary [0, " + std::to_string(V) + ")");
    }
    k::row_to_f32(wte, ids[t], x.data() + int64_t(t) * C);
  }
  // The input half of every gate for all steps at once; only the recurrent half is sequential.
  std::vector<float> gi(size_t(T) * 3 * H);  // (T, 3H) rows r | z | n
  k::linear(x.data(), C, w.gru_w_ih, w.gru_b_ih, gi.data(), 3 * H, T, nt);
  std::vector<float> h(size_t(H), 0.0f);   // (H)
  std::vector<float> gh(size_t(3) * H);    // (3H) W_hh h + b_hh, rows r | z | n
  for (int t = 0; t < T; ++t) {
    k::matvec(w.gru_w_hh, h.data(), w.gru_b_hh, gh.data(), nt);
    const float* g = gi.data() + int64_t(t) * 3 * H;
    for (int i = 0; i < H; ++i) {
      const float r = 1.0f / (1.0f + std::exp(-(g[i] + gh[i])));
      const float z = 1.0f / (1.0f + std::exp(-(g[H + i] + gh[H + i])));
      const float n = std::tanh(g[2 * H + i] + r * gh[2 * H + i]);
      h[i] = (1.0f - z) * n + z * h[i];
    }
  }
  std::vector<float> out(static_cast<size_t>(C));  // (C)
  k::matvec(w.gru_proj_w, h.data(), w.gru_proj_b, out.data(), nt);
  return out;
}

}  // namespace mm
