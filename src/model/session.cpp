// Incremental hourglass decoding. One recursive routine, run_level(l, rows), processes a chunk of
// `rows` new tokens of level l, whatever their number: a prompt (prefill), a window rebuild or a
// single decoding step. With t the window-relative index of a level-l token and K the level's
// shorten factor (deepmesh-model.md §2.4):
//   - the pre-blocks run on the chunk (self-attention over the level's cache [0, t]);
//   - inner token j is formed when t = K·j from [h(K·j − K + 1) … h(K·j)] (h < 0 is zero: the
//     causal shift by K − 1), down-projected, run through level l + 1, up-projected; the carry
//     keeps the last K − 1 pre-block outputs between chunks;
//   - token t receives chunk (t mod K) of the up-sampled inner token floor(t / K) plus its own
//     pre-block output (the residual), then the post-blocks run.
// RoPE positions are level-local and absolute: window start / stride(l) + t.
#include "meshmosaic/model/session.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "meshmosaic/kernels/kernels.h"

namespace mm {

namespace k = kernels;

Result<DType> parse_kv_dtype(std::string_view name, std::string_view option) {
  const std::optional<DType> d = parse_dtype(name);
  if (d == DType::f32 || d == DType::f16) return *d;
  return usage_error(std::string(option) + ": unknown KV cache dtype '" + std::string(name) + "' (f32, f16)");
}

int64_t window_start(const DecoderConfig& d, int64_t p) {
  if (p < d.window) return 0;
  return int64_t(d.slide) * ((p - d.window) / d.slide + 1);
}

namespace {

// Level-0 rows of a prompt or window rebuild run at once (a multiple of the hourglass stride 9):
// longer ones run in chunks, which bounds the scratch (a DeepMesh-sized chunk needs ~190 MB of
// activations; a whole 9000-token window would need 0.75 GB) at no cost in GEMM efficiency.
constexpr int64_t kChunkRows = 2304;
// Sequences longer than this would lose exactness of float(position) in RoPE.
constexpr int64_t kMaxSequence = int64_t(1) << 24;

// An uninitialised buffer: pages are touched (and become resident) only when written.
template <class T>
struct BasicBuffer {
  std::unique_ptr<T[]> data;
  size_t size = 0;
  void ensure(size_t n) {
    if (n > size) {
      data.reset(new T[n]);
      size = n;
    }
  }
  T* get() const { return data.get(); }
};
using Buffer = BasicBuffer<float>;

struct LayerCache {
  BasicBuffer<unsigned char> k;  // (n_head, capacity, head_size) of the KV dtype
  BasicBuffer<unsigned char> v;  // (n_head, capacity, head_size)
};

struct CondKV {
  std::vector<float> k;  // (n_head, n_ctx, head_size)
  std::vector<float> v;  // (n_head, n_ctx, head_size)
};

struct LevelState {
  int64_t ws = 0;        // window start, level-local absolute position
  int64_t n = 0;         // tokens of this level in the window so far
  int64_t capacity = 0;  // KV slots per layer
  int shorten = 0;       // K (0 for the innermost level)
  std::vector<LayerCache> pre, post;
  std::vector<CondKV> cond_pre, cond_post;
  std::vector<float> carry;    // (K − 1, C): h(n − K + 1 … n − 1), zeros before the window start
  std::vector<float> last_up;  // (K, C): up-sampled chunks of the newest inner token
  Buffer x;                    // (rows_max, C) chunk activations
  Buffer rope_cos, rope_sin;   // (rows_max, head_size / 2)
  Buffer group;                // (inner_rows_max, K·C) down-sampler input
  Buffer up;                   // (inner_rows_max, K·C) up-sampler output
};

}  // namespace

struct Session::Impl {
  const Model* model = nullptr;
  int nt = 1;
  DType kv_dtype = DType::f32;
  int n_ctx = 0;
  std::vector<LevelState> levels;
  std::vector<int32_t> tokens;
  int64_t ws0 = 0;        // level-0 window start of the last processed token
  bool started = false;
  int64_t rows_max = 0;   // level-0 rows the chunk buffers hold
  // Shared scratch (blocks of different levels never run interleaved).
  Buffer a;               // (rows_max, C) normalised input
  Buffer qkv;             // (rows_max, 3C) q | k | v, then cross-attention queries (rows, C)
  Buffer att;             // (rows_max, C) attention output, heads concatenated
  Buffer g, u;            // (min(rows_max, kMlpRows), I) SwiGLU
  std::vector<float> zeros;   // (C)
  std::vector<float> carry_tmp;  // (K − 1, C)
  std::vector<float> logits;  // (V)
  double kv_bytes = 0.0;

  const DecoderConfig& dc() const { return model->config().decoder; }

  void ensure_rows(int64_t rows) {
    if (rows <= rows_max) return;
    const DecoderConfig& d = dc();
    const int64_t C = d.n_embd, half = d.head_size / 2;
    for (size_t l = 0; l < levels.size(); ++l) {
      LevelState& st = levels[l];
      const int64_t stride = model->level_stride(int(l));
      const int64_t r = (rows + stride - 1) / stride + 1;
      st.x.ensure(size_t(r * C));
      st.rope_cos.ensure(size_t(r * half));
      st.rope_sin.ensure(size_t(r * half));
      if (st.shorten > 0) {
        const int64_t ri = (r + st.shorten - 1) / st.shorten + 1;
        st.group.ensure(size_t(ri * st.shorten * C));
        st.up.ensure(size_t(ri * st.shorten * C));
      }
    }
    a.ensure(size_t(rows * C));
    qkv.ensure(size_t(rows * 3 * C));
    att.ensure(size_t(rows * C));
    g.ensure(size_t(rows * d.intermediate_size));
    u.ensure(size_t(rows * d.intermediate_size));
    rows_max = rows;
  }

  void reset_window(int64_t start) {
    ws0 = start;
    for (size_t l = 0; l < levels.size(); ++l) {
      LevelState& st = levels[l];
      st.ws = start / model->level_stride(int(l));
      st.n = 0;
      std::fill(st.carry.begin(), st.carry.end(), 0.0f);
      std::fill(st.last_up.begin(), st.last_up.end(), 0.0f);
    }
  }

  void embed(const int32_t* ids, int64_t rows) {
    const int64_t C = dc().n_embd;
    const kernels::Matrix& wte = model->weights().decoder.wte;
    float* x = levels[0].x.get();
    for (int64_t i = 0; i < rows; ++i) k::row_to_f32(wte, ids[i], x + i * C);
  }

  // One decoder block on the chunk x (rows, C) of level l whose first row has window index t0.
  // With `last_only`, only the last row continues past the self-attention K/V (the final block:
  // the other rows' outputs are never read).
  void block(int l, bool post, int bi, int64_t rows, int64_t t0, bool last_only) {
    const DecoderConfig& d = dc();
    LevelState& st = levels[l];
    const BlockWeights& w = post ? model->weights().decoder.levels[l].post[bi] : model->weights().decoder.levels[l].pre[bi];
    LayerCache& cache = post ? st.post[bi] : st.pre[bi];
    const CondKV& ckv = post ? st.cond_post[bi] : st.cond_pre[bi];
    const int C = d.n_embd, H = d.n_head, D = d.head_size, I = d.intermediate_size, half = D / 2;
    const int64_t cap = st.capacity;
    float* x = st.x.get();
    float* a = this->a.get();
    float* qkv = this->qkv.get();
    float* att = this->att.get();
    const int m = int(rows);

    // Self-attention: q | k | v, RoPE on q and k, k and v appended to the cache.
    k::rmsnorm(x, w.norm_1, a, m, C, d.norm_eps, nt);
    k::linear(a, C, w.attn_qkv, nullptr, qkv, 3 * C, m, nt);
    const float* cos_t = st.rope_cos.get();
    const float* sin_t = st.rope_sin.get();
    unsigned char* kc = cache.k.get();
    unsigned char* vc = cache.v.get();
#pragma omp parallel for num_threads(nt) schedule(static) if (m >= 16)
    for (int i = 0; i < m; ++i) {
      float* row = qkv + int64_t(i) * 3 * C;
      const int64_t slot = t0 + i;
      for (int h = 0; h < H; ++h) {
        k::rope_apply(row + h * D, D, cos_t + int64_t(i) * half, sin_t + int64_t(i) * half);
        k::rope_apply(row + C + h * D, D, cos_t + int64_t(i) * half, sin_t + int64_t(i) * half);
        f32_to_dtype(kv_dtype, row + C + h * D, D, kc + dtype_row_bytes(kv_dtype, (h * cap + slot) * D));
        f32_to_dtype(kv_dtype, row + 2 * C + h * D, D, vc + dtype_row_bytes(kv_dtype, (h * cap + slot) * D));
      }
    }
    const int r0 = last_only ? m - 1 : 0;
    const int nq = m - r0;
    x += int64_t(r0) * C;
    k::AttentionArgs sa;
    sa.n_q = nq;
    sa.n_kv = int(t0 + rows);
    sa.n_head = H;
    sa.head_dim = D;
    sa.scale = 1.0f / std::sqrt(float(D));
    sa.causal = true;
    sa.kv_dtype = kv_dtype;
    sa.q = qkv + int64_t(r0) * 3 * C;
    sa.q_row = 3 * C;
    sa.q_head = D;
    sa.k = kc;
    sa.k_row = D;
    sa.k_head = cap * D;
    sa.v = vc;
    sa.v_row = D;
    sa.v_head = cap * D;
    sa.out = att;
    sa.out_row = C;
    sa.out_head = D;
    k::attention(sa, nt);
    k::linear(att, C, w.attn_proj, nullptr, x, C, nq, nt, true);

    // Cross-attention to the condition (K/V precomputed per block).
    k::rmsnorm(x, w.norm_cross, a, nq, C, d.norm_eps, nt);
    k::linear(a, C, w.cross_q, nullptr, qkv, C, nq, nt);
    k::AttentionArgs ca;
    ca.n_q = nq;
    ca.n_kv = n_ctx;
    ca.n_head = H;
    ca.head_dim = D;
    ca.scale = 1.0f / std::sqrt(float(D));
    ca.q = qkv;
    ca.q_row = C;
    ca.q_head = D;
    ca.k = ckv.k.data();
    ca.k_row = D;
    ca.k_head = int64_t(n_ctx) * D;
    ca.v = ckv.v.data();
    ca.v_row = D;
    ca.v_head = int64_t(n_ctx) * D;
    ca.out = att;
    ca.out_row = C;
    ca.out_head = D;
    k::attention(ca, nt);
    k::linear(att, C, w.cross_out, nullptr, x, C, nq, nt, true);

    // SwiGLU: x += w3 (SiLU(w1 a) ⊙ w2 a).
    k::rmsnorm(x, w.norm_2, a, nq, C, d.norm_eps, nt);
    if (nq == 1) {
      k::matvec_swiglu(w.mlp_w1, w.mlp_w2, a, g.get(), nt);
      k::matvec(w.mlp_w3, g.get(), nullptr, x, nt, true);
    } else {
      k::linear(a, C, w.mlp_w1, nullptr, g.get(), I, nq, nt);
      k::linear(a, C, w.mlp_w2, nullptr, u.get(), I, nq, nt);
      k::silu_mul(g.get(), u.get(), g.get(), int64_t(nq) * I);
      k::linear(g.get(), I, w.mlp_w3, nullptr, x, C, nq, nt, true);
    }
    if (rows == 1) kv_bytes += double(dtype_row_bytes(kv_dtype, (t0 + 1) * 2 * C)) + double(n_ctx) * 2 * C * sizeof(float);
  }

  const float* h_at(const LevelState& st, int64_t t, int64_t t0) const {
    const int64_t C = dc().n_embd;
    if (t < 0) return zeros.data();
    if (t < t0) return st.carry.data() + (t - (t0 - (st.shorten - 1))) * C;
    return st.x.get() + (t - t0) * C;
  }

  // Runs `rows` new tokens of level l, held in levels[l].x, in place.
  void run_level(int l, int64_t rows) {
    const DecoderConfig& d = dc();
    LevelState& st = levels[l];
    const int64_t t0 = st.n;
    const int64_t C = d.n_embd;
    const int half = d.head_size / 2;
    const bool rope_bf16 = d.rope_bf16;
    const float* theta = model->rope_theta().data();
    for (int64_t i = 0; i < rows; ++i) {
      k::rope_table(st.ws + t0 + i, half, theta, rope_bf16, st.rope_cos.get() + i * half, st.rope_sin.get() + i * half);
    }
    const HourglassLevel& lv = d.levels[l];
    const bool has_inner = st.shorten > 0;
    const bool final_level = l == 0;
    for (int i = 0; i < lv.n_pre; ++i) {
      block(l, false, i, rows, t0, final_level && !has_inner && i == lv.n_pre - 1);
    }
    if (has_inner) {
      const int K = st.shorten;
      const LevelWeights& lw = model->weights().decoder.levels[l];
      const int64_t j_first = (t0 + K - 1) / K;
      const int64_t j_end = (t0 + rows - 1) / K + 1;
      const int64_t m = std::max<int64_t>(0, j_end - j_first);
      float* group = st.group.get();
      for (int64_t jj = 0; jj < m; ++jj) {
        const int64_t j = j_first + jj;
        for (int s = 0; s < K; ++s) {
          std::memcpy(group + (jj * K + s) * C, h_at(st, K * j - (K - 1) + s, t0), sizeof(float) * C);
        }
      }
      for (int s = 0; s < K - 1; ++s) {
        std::memcpy(carry_tmp.data() + s * C, h_at(st, t0 + rows - (K - 1) + s, t0), sizeof(float) * C);
      }
      std::copy(carry_tmp.begin(), carry_tmp.begin() + (K - 1) * C, st.carry.begin());
      float* up = st.up.get();
      if (m > 0) {
        LevelState& inner = levels[l + 1];
        k::linear(group, K * C, lw.down_w, lw.down_b, inner.x.get(), C, int(m), nt);
        run_level(l + 1, m);
        k::linear(inner.x.get(), C, lw.up_w, lw.up_b, up, K * C, int(m), nt);
      }
      float* x = st.x.get();
      for (int64_t i = 0; i < rows; ++i) {
        const int64_t t = t0 + i, j = t / K, s = t % K;
        const float* src = j >= j_first ? up + ((j - j_first) * K + s) * C : st.last_up.data() + s * C;
        k::add(x + i * C, src, C);
      }
      if (m > 0) std::memcpy(st.last_up.data(), up + (m - 1) * K * C, sizeof(float) * K * C);
      for (int i = 0; i < lv.n_post; ++i) block(l, true, i, rows, t0, final_level && i == lv.n_post - 1);
    }
    st.n += rows;
  }

  // Runs tokens[first … first + rows) at level 0, in chunks of at most kChunkRows, and computes
  // the logits of the last one.
  void forward(int64_t first, int64_t rows) {
    const DecoderConfig& d = dc();
    const int C = d.n_embd;
    kv_bytes = 0.0;
    int64_t chunk = 0;
    for (int64_t done = 0; done < rows; done += chunk) {
      chunk = std::min(kChunkRows, rows - done);
      ensure_rows(chunk);
      embed(tokens.data() + first + done, chunk);
      run_level(0, chunk);
    }
    const float* last = levels[0].x.get() + (chunk - 1) * C;
    k::rmsnorm(last, model->weights().decoder.ln_f, a.get(), 1, C, d.norm_eps, 1);
    k::matvec(model->weights().decoder.lm_head, a.get(), nullptr, logits.data(), nt);
  }

  Status check_token(int32_t id) const {
    if (id < 0 || id >= dc().vocab_size) {
      return input_error("token id " + std::to_string(id) + " is outside the vocabulary [0, " +
                         std::to_string(dc().vocab_size) + ")");
    }
    return {};
  }
};

Session::Session(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Session::Session(Session&&) noexcept = default;
Session& Session::operator=(Session&&) noexcept = default;
Session::~Session() = default;

Result<Session> Session::create(const Model& model, const Condition& condition, int n_threads, DType kv_dtype) {
  if (kv_dtype != DType::f32 && kv_dtype != DType::f16) {
    return usage_error(std::string("KV cache dtype ") + dtype_name(kv_dtype) + ": only f32 and f16 are supported");
  }
  const ModelConfig& config = model.config();
  const DecoderConfig& d = config.decoder;
  const int C = d.n_embd, H = d.n_head, D = d.head_size;
  if (condition.n_embd != C) {
    return input_error("the condition has width " + std::to_string(condition.n_embd) + ", the decoder expects " +
                       std::to_string(C));
  }
  if (condition.n_tokens < 1 || condition.data.size() != size_t(condition.n_tokens) * C) {
    return input_error("the condition holds no tokens or is inconsistent");
  }
  auto impl = std::make_unique<Impl>();
  impl->model = &model;
  impl->nt = std::max(1, n_threads);
  impl->kv_dtype = kv_dtype;
  impl->n_ctx = condition.n_tokens;
  impl->zeros.assign(size_t(C), 0.0f);
  impl->logits.assign(size_t(d.vocab_size), 0.0f);
  int max_shorten = 1;
  const int n_ctx = condition.n_tokens;
  std::vector<float> kv(size_t(n_ctx) * 2 * C);  // (n_ctx, 2C) k | v
  auto make_cond = [&](const BlockWeights& w) {
    k::linear(condition.data.data(), C, w.cross_kv, nullptr, kv.data(), 2 * C, n_ctx, impl->nt);
    CondKV ckv;
    ckv.k.resize(size_t(H) * n_ctx * D);
    ckv.v.resize(size_t(H) * n_ctx * D);
    for (int j = 0; j < n_ctx; ++j) {
      for (int h = 0; h < H; ++h) {
        std::memcpy(ckv.k.data() + (int64_t(h) * n_ctx + j) * D, kv.data() + int64_t(j) * 2 * C + h * D, sizeof(float) * D);
        std::memcpy(ckv.v.data() + (int64_t(h) * n_ctx + j) * D, kv.data() + int64_t(j) * 2 * C + C + h * D,
                    sizeof(float) * D);
      }
    }
    return ckv;
  };
  impl->levels.resize(size_t(config.n_levels()));
  for (int l = 0; l < config.n_levels(); ++l) {
    LevelState& st = impl->levels[l];
    const LevelWeights& lw = model.weights().decoder.levels[l];
    st.capacity = model.level_capacity(l);
    st.shorten = d.levels[l].shorten;
    max_shorten = std::max(max_shorten, st.shorten);
    const size_t cache_bytes = size_t(dtype_row_bytes(kv_dtype, int64_t(H) * st.capacity * D));
    st.pre.resize(lw.pre.size());
    st.post.resize(lw.post.size());
    for (auto* caches : {&st.pre, &st.post}) {
      for (LayerCache& c : *caches) {
        c.k.ensure(cache_bytes);
        c.v.ensure(cache_bytes);
      }
    }
    for (const BlockWeights& w : lw.pre) st.cond_pre.push_back(make_cond(w));
    for (const BlockWeights& w : lw.post) st.cond_post.push_back(make_cond(w));
    if (st.shorten > 0) {
      st.carry.assign(size_t(st.shorten - 1) * C, 0.0f);
      st.last_up.assign(size_t(st.shorten) * C, 0.0f);
    }
  }
  impl->carry_tmp.assign(size_t(max_shorten) * C, 0.0f);
  // A window rebuild re-runs window − slide + 1 tokens; reserve that (and a step) up front.
  impl->ensure_rows(std::clamp<int64_t>(d.window - d.slide + 1, 1, kChunkRows));
  return Session(std::move(impl));
}

Result<std::span<const float>> Session::begin(std::span<const int32_t> prompt) {
  Impl& s = *impl_;
  const DecoderConfig& d = s.dc();
  if (prompt.empty()) return input_error("the prompt is empty (it needs at least the BOS token)");
  if (static_cast<int64_t>(prompt.size()) > d.window) {
    return input_error("the prompt has " + std::to_string(prompt.size()) + " tokens, more than the window of " +
                       std::to_string(d.window));
  }
  for (int32_t id : prompt) MM_RETURN_IF_ERROR(s.check_token(id));
  s.tokens.assign(prompt.begin(), prompt.end());
  s.reset_window(0);
  s.forward(0, static_cast<int64_t>(prompt.size()));
  s.started = true;
  return std::span<const float>(s.logits);
}

Result<std::span<const float>> Session::step(int32_t token) {
  Impl& s = *impl_;
  if (!s.started) return internal_error("Session::step called before begin");
  MM_RETURN_IF_ERROR(s.check_token(token));
  const int64_t p = static_cast<int64_t>(s.tokens.size());
  if (p >= kMaxSequence) return input_error("the sequence reached the engine's limit of " + std::to_string(kMaxSequence) + " tokens");
  s.tokens.push_back(token);
  const int64_t start = window_start(s.dc(), p);
  if (start != s.ws0) {
    // Slide: rebuild the window [start, p] from scratch in one batched pass (§5.4).
    s.reset_window(start);
    s.forward(start, p - start + 1);
  } else {
    s.forward(p, 1);
  }
  return std::span<const float>(s.logits);
}

std::span<const int32_t> Session::tokens() const { return impl_->tokens; }
std::span<const float> Session::logits() const { return impl_->logits; }
const Model& Session::model() const { return *impl_->model; }
int Session::n_threads() const { return impl_->nt; }
DType Session::kv_dtype() const { return impl_->kv_dtype; }
double Session::last_step_kv_bytes() const { return impl_->kv_bytes; }

}  // namespace mm
