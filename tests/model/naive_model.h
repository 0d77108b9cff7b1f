// A deliberately naive, uncached implementation of the decoder and encoder, written literally
// from deepmesh-model.md §2.4 (pad, shift by K − 1, group, inner level, up-sample, residual,
// truncate) with the scalar reference kernels. The engine's incremental decoding is tested
// against it. Test code only.
#pragma once

#include <cmath>
#include <cstring>
#include <vector>

#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/kernels/reference.h"
#include "meshmosaic/model/model.h"

namespace mm::naive {

using Mat = std::vector<float>;  // row-major

// Weights of the naive model are f32 (it runs models bound from f32 TensorMaps).
inline Mat linear(const Mat& x, int m, int k, const kernels::Matrix& w, const float* b, int n) {
  Mat y(size_t(m) * n);
  kernels::ref::linear(x.data(), w.f32(), b, y.data(), m, n, k);
  return y;
}

inline Mat rmsnorm(const Mat& x, int m, int n, const float* w, float eps) {
  Mat y(x.size());
  kernels::ref::rmsnorm(x.data(), w, y.data(), m, n, eps);
  return y;
}

inline Mat layernorm(const Mat& x, int m, int n, const float* w, const float* b, float eps) {
  Mat y(x.size());
  kernels::ref::layernorm(x.data(), w, b, y.data(), m, n, eps);
  return y;
}

// Multi-head attention; q (nq, H·d), k/v (nk, H·d) head-major.
inline Mat attend(const Mat& q, const Mat& k, const Mat& v, int nq, int nk, int H, int d, bool causal) {
  Mat out(size_t(nq) * H * d);
  kernels::AttentionArgs a;
  a.n_q = nq;
  a.n_kv = nk;
  a.n_head = H;
  a.head_dim = d;
  a.scale = 1.0f / std::sqrt(float(d));
  a.causal = causal;
  a.q = q.data();
  a.q_row = H * d;
  a.q_head = d;
  a.k = k.data();
  a.k_row = H * d;
  a.k_head = d;
  a.v = v.data();
  a.v_row = H * d;
  a.v_head = d;
  a.out = out.data();
  a.out_row = H * d;
  a.out_head = d;
  kernels::ref::attention(a);
  return out;
}

inline void add_to(Mat& x, const Mat& y) {
  for (size_t i = 0; i < x.size(); ++i) x[i] += y[i];
}

inline void block(const Model& model, const BlockWeights& w, const Mat& cond, int n_ctx, Mat& x, int T, int64_t pos0) {
  const DecoderConfig& d = model.config().decoder;
  const int C = d.n_embd, H = d.n_head, D = d.head_size, I = d.intermediate_size;
  Mat a = rmsnorm(x, T, C, w.norm_1, d.norm_eps);
  Mat qkv = linear(a, T, C, w.attn_qkv, nullptr, 3 * C);
  Mat q(size_t(T) * C), k(size_t(T) * C), v(size_t(T) * C);
  std::vector<float> c(D / 2), s(D / 2);
  for (int t = 0; t < T; ++t) {
    kernels::rope_table(pos0 + t, D / 2, model.rope_theta().data(), d.rope_bf16, c.data(), s.data());
    std::memcpy(&q[size_t(t) * C], &qkv[size_t(t) * 3 * C], sizeof(float) * C);
    std::memcpy(&k[size_t(t) * C], &qkv[size_t(t) * 3 * C + C], sizeof(float) * C);
    std::memcpy(&v[size_t(t) * C], &qkv[size_t(t) * 3 * C + 2 * C], sizeof(float) * C);
    for (int h = 0; h < H; ++h) {
      kernels::ref::rope_apply(&q[size_t(t) * C + h * D], D, c.data(), s.data());
      kernels::ref::rope_apply(&k[size_t(t) * C + h * D], D, c.data(), s.data());
    }
  }
  add_to(x, linear(attend(q, k, v, T, T, H, D, true), T, C, w.attn_proj, nullptr, C));
  a = rmsnorm(x, T, C, w.norm_cross, d.norm_eps);
  Mat cq = linear(a, T, C, w.cross_q, nullptr, C);
  Mat ckv = linear(cond, n_ctx, C, w.cross_kv, nullptr, 2 * C);
  Mat ck(size_t(n_ctx) * C), cv(size_t(n_ctx) * C);
  for (int j = 0; j < n_ctx; ++j) {
    std::memcpy(&ck[size_t(j) * C], &ckv[size_t(j) * 2 * C], sizeof(float) * C);
    std::memcpy(&cv[size_t(j) * C], &ckv[size_t(j) * 2 * C + C], sizeof(float) * C);
  }
  add_to(x, linear(attend(cq, ck, cv, T, n_ctx, H, D, false), T, C, w.cross_out, nullptr, C));
  a = rmsnorm(x, T, C, w.norm_2, d.norm_eps);
  Mat g = linear(a, T, C, w.mlp_w1, nullptr, I);
  Mat u = linear(a, T, C, w.mlp_w2, nullptr, I);
  kernels::ref::silu(g.data(), int64_t(g.size()));
  for (size_t i = 0; i < g.size(); ++i) g[i] *= u[i];
  add_to(x, linear(g, T, I, w.mlp_w3, nullptr, C));
}

// One level of §2.4 on h (T, C); RoPE positions pos0 + t.
inline void level(const Model& model, int l, const Mat& cond, int n_ctx, Mat& h, int T, int64_t pos0) {
  const DecoderConfig& d = model.config().decoder;
  const LevelWeights& lw = model.weights().decoder.levels[l];
  const int C = d.n_embd;
  for (const BlockWeights& w : lw.pre) block(model, w, cond, n_ctx, h, T, pos0);
  const int K = d.levels[l].shorten;
  if (K == 0) return;
  // 1. pad to T' = ceil(T/K)·K with the value 2.0 (never used); 2. keep it as the residual
  const int Tp = (T + K - 1) / K * K;
  Mat r(size_t(Tp) * C, 2.0f);
  std::memcpy(r.data(), h.data(), sizeof(float) * size_t(T) * C);
  // 3. shift right by K − 1 (zeros in front, drop the last K − 1)
  Mat shifted(size_t(Tp) * C, 0.0f);
  std::memcpy(shifted.data() + size_t(K - 1) * C, r.data(), sizeof(float) * size_t(Tp - (K - 1)) * C);
  // 4. group K consecutive vectors (element s at features s·C …) and down-sample
  const int Ti = Tp / K;
  Mat inner = linear(shifted, Ti, K * C, lw.down_w, lw.down_b, C);
  // 5. inner level at positions pos0 / K + j
  level(model, l + 1, cond, n_ctx, inner, Ti, pos0 / K);
  // 6. up-sample: chunk s of inner token j → position K·j + s; 7. add the residual, truncate
  Mat up = linear(inner, Ti, C, lw.up_w, lw.up_b, K * C);
  for (int t = 0; t < T; ++t) {
    for (int c = 0; c < C; ++c) h[size_t(t) * C + c] = up[size_t(t) * C + c] + r[size_t(t) * C + c];
  }
  for (const BlockWeights& w : lw.post) block(model, w, cond, n_ctx, h, T, pos0);
}

// Logits (T, V) of a full forward over `tokens`, RoPE offset `offset` at level 0.
inline Mat forward(const Model& model, const Condition& cond, const std::vector<int32_t>& tokens, int64_t offset) {
  const DecoderConfig& d = model.config().decoder;
  const int C = d.n_embd, T = int(tokens.size());
  Mat h(size_t(T) * C);
  for (int t = 0; t < T; ++t) {
    std::memcpy(&h[size_t(t) * C], model.weights().decoder.wte.f32() + int64_t(tokens[t]) * C, sizeof(float) * C);
  }
  level(model, 0, cond.data, cond.n_tokens, h, T, offset);
  Mat a = rmsnorm(h, T, C, model.weights().decoder.ln_f, d.norm_eps);
  return linear(a, T, C, model.weights().decoder.lm_head, nullptr, d.vocab_size);
}

inline Mat gelu(Mat x) {
  kernels::ref::gelu(x.data(), int64_t(x.size()));
  return x;
}

// Michelangelo encoder + projections, literally from deepmesh-tokenizer-encoder.md B.3-B.5.
inline Mat encode(const Model& model, const std::vector<float>& points, int n, Mat* latents_out) {
  const EncoderConfig& e = model.config().encoder;
  const EncoderWeights& w = model.weights().encoder;
  const int W = e.width, nh = e.n_head, dh = W / nh, Q = e.n_latents + 1, R = e.mlp_ratio * W;
  const int F = e.input_features(), in = 3 + e.point_feats;
  Mat feat(size_t(n) * F);
  for (int i = 0; i < n; ++i) {
    const float* p = &points[size_t(i) * in];
    float* f = &feat[size_t(i) * F];
    for (int c = 0; c < 3; ++c) {
      f[c] = p[c];
      for (int j = 0; j < e.n_freqs; ++j) {
        const float a = p[c] * float(1 << j);
        f[3 + c * e.n_freqs + j] = std::sin(a);
        f[3 + 3 * e.n_freqs + c * e.n_freqs + j] = std::cos(a);
      }
    }
    for (int c = 0; c < e.point_feats; ++c) f[3 + 6 * e.n_freqs + c] = p[3 + c];
  }
  Mat data = linear(feat, n, F, w.input_proj_w, w.input_proj_b, W);
  Mat x(w.query.f32(), w.query.f32() + size_t(Q) * W);
  Mat q = linear(layernorm(x, Q, W, w.x_ln_1_w, w.x_ln_1_b, e.norm_eps), Q, W, w.x_c_q, nullptr, W);
  Mat kv = linear(layernorm(data, n, W, w.x_ln_2_w, w.x_ln_2_b, e.norm_eps), n, W, w.x_c_kv, nullptr, 2 * W);
  Mat kk(size_t(n) * W), vv(size_t(n) * W);
  for (int j = 0; j < n; ++j) {
    std::memcpy(&kk[size_t(j) * W], &kv[size_t(j) * 2 * W], sizeof(float) * W);
    std::memcpy(&vv[size_t(j) * W], &kv[size_t(j) * 2 * W + W], sizeof(float) * W);
  }
  add_to(x, linear(attend(q, kk, vv, Q, n, nh, dh, false), Q, W, w.x_c_proj_w, w.x_c_proj_b, W));
  add_to(x, linear(gelu(linear(layernorm(x, Q, W, w.x_ln_3_w, w.x_ln_3_b, e.norm_eps), Q, W, w.x_fc_w, w.x_fc_b, R)), Q,
                   R, w.x_proj_w, w.x_proj_b, W));
  for (const EncoderBlockWeights& b : w.blocks) {
    Mat qkv = linear(layernorm(x, Q, W, b.ln_1_w, b.ln_1_b, e.norm_eps), Q, W, b.c_qkv, nullptr, 3 * W);
    Mat q2(size_t(Q) * W), k2(size_t(Q) * W), v2(size_t(Q) * W);
    for (int i = 0; i < Q; ++i) {
      std::memcpy(&q2[size_t(i) * W], &qkv[size_t(i) * 3 * W], sizeof(float) * W);
      std::memcpy(&k2[size_t(i) * W], &qkv[size_t(i) * 3 * W + W], sizeof(float) * W);
      std::memcpy(&v2[size_t(i) * W], &qkv[size_t(i) * 3 * W + 2 * W], sizeof(float) * W);
    }
    add_to(x, linear(attend(q2, k2, v2, Q, Q, nh, dh, false), Q, W, b.c_proj_w, b.c_proj_b, W));
    add_to(x, linear(gelu(linear(layernorm(x, Q, W, b.ln_2_w, b.ln_2_b, e.norm_eps), Q, W, b.fc_w, b.fc_b, R)), Q, R,
                     b.proj_w, b.proj_b, W));
  }
  x = layernorm(x, Q, W, w.ln_post_w, w.ln_post_b, e.norm_eps);
  if (latents_out) *latents_out = x;
  const int D = e.cond_dim, C = model.config().decoder.n_embd;
  Mat head(x.begin(), x.begin() + W), rest(x.begin() + W, x.end());
  Mat p0 = linear(head, 1, W, w.cond_head_proj_w, w.cond_head_proj_b, D);
  Mat p1 = linear(rest, Q - 1, W, w.cond_proj_w, w.cond_proj_b, D);
  p0.insert(p0.end(), p1.begin(), p1.end());
  return layernorm(linear(p0, Q, D, w.linear_w, w.linear_b, C), Q, C, w.norm_w, w.norm_b, 1e-5f);
}

}  // namespace mm::naive
