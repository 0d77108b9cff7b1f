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
#include <memory>
#include <string>
#include <vector>

#include "meshmosaic/kernels/kernels.h"

namespace mm {

namespace k = kernels;

namespace {

bool is_kv_dtype(DType d) { return d == DType::f32 || d == DType::f16 || d == DType::q8_0; }

}  // namespace

Result<DType> parse_kv_dtype(std::string_view name, std::string_view option) {
  const std::optional<DType> d = parse_dtype(name);
  if (d && is_kv_dtype(*d)) return *d;
  return usage_error(std::string(option) + ": unknown KV cache dtype '" + std::string(name) + "' (f32, f16, q8_0)");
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

// An uninitialised, 64-byte aligned buffer: pages are touched (and become resident) only when written.
template <class T>
struct BasicBuffer {
  kernels::AlignedArray<T> data;
  size_t size = 0;
  void ensure(size_t n) {
    if (n > size) {
      data = kernels::aligned_array<T>(n);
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

struct LevelCondKV {
  std::vector<CondKV> pre, post;  // per block
};

struct LevelState {
  int64_t ws = 0;        // window start, level-local absolute position
  int64_t n = 0;         // tokens of this level in the window so far
  int64_t capacity = 0;  // KV slots per layer
  int shorten = 0;       // K (0 for the innermost level)
  std::vector<LayerCache> pre, post;
  std::vector<float> carry;    // (K − 1, C): h(n − K + 1 … n − 1), zeros before the window start
  std::vector<float> last_up;  // (K, C): up-sampled chunks of the newest inner token
  Buffer x;                    // (rows_max, C) chunk activations
  Buffer rope_cos, rope_sin;   // (rows_max, head_size / 2)
  Buffer group;                // (inner_rows_max, K·C) down-sampler input
  Buffer up;                   // (inner_rows_max, K·C) up-sampler output
};

// Floats of each chunk buffer for `rows` level-0 rows (Session::Impl::ensure_rows), written once
// for the session and for session_bytes.
struct RowBufferSizes {
  struct Level {
    size_t x = 0, rope = 0, group = 0;  // x; rope_cos and rope_sin each; group and up each
  };
  std::vector<Level> levels;
  size_t a = 0, qkv = 0, mlp = 0;  // a and att each; qkv; g and u each
};

RowBufferSizes row_buffer_sizes(const Model& model, int64_t rows) {
  const DecoderConfig& d = model.config().decoder;
  const int64_t C = d.n_embd, half = d.head_size / 2;
  RowBufferSizes sizes;
  sizes.levels.resize(d.levels.size());
  for (size_t l = 0; l < d.levels.size(); ++l) {
    const int64_t stride = model.level_stride(int(l));
    const int64_t r = (rows + stride - 1) / stride + 1;
    RowBufferSizes::Level& n = sizes.levels[l];
    n.x = size_t(r * C);
    n.rope = size_t(r * half);
    if (const int64_t shorten = d.levels[l].shorten; shorten > 0) {
      const int64_t ri = (r + shorten - 1) / shorten + 1;
      n.group = size_t(ri * shorten * C);
    }
  }
  sizes.a = size_t(rows * C);
  sizes.qkv = size_t(rows * 3 * C);
  sizes.mlp = size_t(rows * d.intermediate_size);
  return sizes;
}

}  // namespace

struct ConditionKV {
  const Model* model = nullptr;
  int n_ctx = 0;
  std::vector<LevelCondKV> levels;
};

struct Session::Impl {
  const Model* model = nullptr;
  std::shared_ptr<const ConditionKV> condition;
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
    const RowBufferSizes sizes = row_buffer_sizes(*model, rows);
    for (size_t l = 0; l < levels.size(); ++l) {
      LevelState& st = levels[l];
      const RowBufferSizes::Level& n = sizes.levels[l];
      st.x.ensure(n.x);
      st.rope_cos.ensure(n.rope);
      st.rope_sin.ensure(n.rope);
      if (st.shorten > 0) {
        st.group.ensure(n.group);
        st.up.ensure(n.group);
      }
    }
    a.ensure(sizes.a);
    qkv.ensure(sizes.qkv);
    att.ensure(sizes.a);
    g.ensure(sizes.mlp);
    u.ensure(sizes.mlp);
    rows_max = rows;
  }

  size_t allocated_bytes() const {
    size_t floats = a.size + qkv.size + att.size + g.size + u.size + zeros.size() + carry_tmp.size() + logits.size();
    size_t bytes = tokens.capacity() * sizeof(int32_t);
    for (const LevelState& st : levels) {
      floats += st.carry.size() + st.last_up.size() + st.x.size + st.rope_cos.size + st.rope_sin.size + st.group.size +
                st.up.size;
      for (const auto* caches : {&st.pre, &st.post})
        for (const LayerCache& c : *caches) bytes += c.k.size + c.v.size;
    }
    return bytes + floats * sizeof(float);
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

  // fn(sequence, threads) for every sequence: one sequence gets all its threads; several run side
  // by side on one thread each (every kernel gives the same result for any thread count).
  template <class Fn>
  static void for_each_sequence(std::span<Impl* const> seqs, Fn fn) {
    if (seqs.empty()) return;
    if (seqs.size() == 1) {
      fn(*seqs[0], seqs[0]->nt);
      return;
    }
    const int n = int(seqs.size());
#pragma omp parallel for num_threads(std::min(seqs[0]->nt, n)) schedule(dynamic, 1)
    for (int i = 0; i < n; ++i) fn(*seqs[i], 1);
  }

  // y = x · wᵀ + b for every sequence of the batch: x and y are the sequences' buffers named by
  // `in` / `out` (row strides ld_in / ld_out). A chunk of m > 1 rows belongs to one sequence (a
  // prompt or a rebuild) and goes to the GEMM; single rows of any number of sequences share one
  // read of w.
  template <class In, class Out>
  static void product(std::span<Impl* const> seqs, const kernels::Matrix& w, const float* bias, In in, int64_t ld_in,
                      Out out, int64_t ld_out, int64_t m, bool accumulate = false) {
    const int nt = seqs[0]->nt;
    if (m > 1) {
      k::linear(in(*seqs[0]), ld_in, w, bias, out(*seqs[0]), ld_out, int(m), nt, accumulate);
      return;
    }
    std::vector<const float*> x(seqs.size());
    std::vector<float*> y(seqs.size());
    for (size_t i = 0; i < seqs.size(); ++i) {
      x[i] = in(*seqs[i]);
      y[i] = out(*seqs[i]);
    }
    k::matvec_batch(w, int(seqs.size()), x.data(), bias, y.data(), nt, accumulate);
  }

  // Self-attention of the chunk's rows: RoPE on q and k of all `rows`, k and v appended to the
  // cache at window indices t0 …, then the queries from row r0 on attend to the cache.
  void self_attention(int l, bool post, int bi, int64_t rows, int r0, int threads) {
    const DecoderConfig& d = dc();
    LevelState& st = levels[l];
    LayerCache& cache = post ? st.post[bi] : st.pre[bi];
    const int C = d.n_embd, H = d.n_head, D = d.head_size, half = D / 2;
    const int64_t cap = st.capacity, t0 = st.n;
    const int m = int(rows);
    float* qkv = this->qkv.get();
    const float* cos_t = st.rope_cos.get();
    const float* sin_t = st.rope_sin.get();
    unsigned char* kc = cache.k.get();
    unsigned char* vc = cache.v.get();
#pragma omp parallel for num_threads(threads) schedule(static) if (m >= 16)
    for (int i = 0; i < m; ++i) {
      float* row = qkv + int64_t(i) * 3 * C;
      const int64_t slot = t0 + i;
      for (int h = 0; h < H; ++h) {
        k::rope_apply(row + h * D, D, cos_t + int64_t(i) * half, sin_t + int64_t(i) * half);
        k::rope_apply(row + C + h * D, D, cos_t + int64_t(i) * half, sin_t + int64_t(i) * half);
        k::row_from_f32(kv_dtype, row + C + h * D, D, kc + dtype_row_bytes(kv_dtype, (h * cap + slot) * D));
        k::row_from_f32(kv_dtype, row + 2 * C + h * D, D, vc + dtype_row_bytes(kv_dtype, (h * cap + slot) * D));
      }
    }
    k::AttentionArgs sa;
    sa.n_q = m - r0;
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
    sa.out = att.get();
    sa.out_row = C;
    sa.out_head = D;
    k::attention(sa, threads);
  }

  // Cross-attention of nq queries (in qkv, row stride C) to the condition's K/V of the block.
  k::AttentionArgs cross_attention_args(int l, bool post, int bi, int nq) const {
    const DecoderConfig& d = dc();
    const CondKV& ckv = post ? condition->levels[l].post[bi] : condition->levels[l].pre[bi];
    const int C = d.n_embd, H = d.n_head, D = d.head_size;
    k::AttentionArgs ca;
    ca.n_q = nq;
    ca.n_kv = n_ctx;
    ca.n_head = H;
    ca.head_dim = D;
    ca.scale = 1.0f / std::sqrt(float(D));
    ca.q = qkv.get();
    ca.q_row = C;
    ca.q_head = D;
    ca.k = ckv.k.data();
    ca.k_row = D;
    ca.k_head = int64_t(n_ctx) * D;
    ca.v = ckv.v.data();
    ca.v_row = D;
    ca.v_head = int64_t(n_ctx) * D;
    ca.out = att.get();
    ca.out_row = C;
    ca.out_head = D;
    return ca;
  }

  // Cross-attention of every sequence (nq > 1: one sequence). Single queries of sequences that
  // share a condition (the candidates of a patch) read its K/V once for all of them.
  static void cross_attention(std::span<Impl* const> seqs, int l, bool post, int bi, int nq) {
    std::vector<Impl*> alone;
    std::vector<const ConditionKV*> done;
    for (Impl* s : seqs) {
      const ConditionKV* c = s->condition.get();
      if (std::find(done.begin(), done.end(), c) != done.end()) continue;
      done.push_back(c);
      std::vector<const float*> q;
      std::vector<float*> out;
      for (Impl* t : seqs) {
        if (t->condition.get() != c) continue;
        q.push_back(t->qkv.get());
        out.push_back(t->att.get());
      }
      if (nq > 1 || q.size() == 1) {
        alone.push_back(s);
      } else {
        k::attention_shared_kv(s->cross_attention_args(l, post, bi, nq), int(q.size()), q.data(), out.data(), s->nt);
      }
    }
    for_each_sequence(alone, [&](Impl& s, int threads) { k::attention(s.cross_attention_args(l, post, bi, nq), threads); });
  }

  // One decoder block on the chunk x (rows, C) of level l of every sequence (rows > 1: one
  // sequence). With `last_only`, only the last row continues past the self-attention K/V (the
  // final block: the other rows' outputs are never read).
  static void block(std::span<Impl* const> seqs, int l, bool post, int bi, int64_t rows, bool last_only) {
    Impl& first = *seqs[0];
    const DecoderConfig& d = first.dc();
    const BlockWeights& w = post ? first.model->weights().decoder.levels[l].post[bi]
                                 : first.model->weights().decoder.levels[l].pre[bi];
    const int C = d.n_embd, I = d.intermediate_size;
    const int r0 = last_only ? int(rows) - 1 : 0;
    const int64_t nq = rows - r0;
    const auto x_all = [l](Impl& s) { return s.levels[l].x.get(); };
    const auto x = [l, r0, C](Impl& s) { return s.levels[l].x.get() + int64_t(r0) * C; };
    const auto a = [](Impl& s) { return s.a.get(); };
    const auto qkv = [](Impl& s) { return s.qkv.get(); };
    const auto att = [](Impl& s) { return s.att.get(); };
    const auto g = [](Impl& s) { return s.g.get(); };
    const auto u = [](Impl& s) { return s.u.get(); };

    // Self-attention: q | k | v, RoPE on q and k, k and v appended to the cache.
    for_each_sequence(seqs, [&](Impl& s, int threads) {
      k::rmsnorm(x_all(s), w.norm_1, s.a.get(), int(rows), C, d.norm_eps, threads);
    });
    product(seqs, w.attn_qkv, nullptr, a, C, qkv, 3 * C, rows);
    for_each_sequence(seqs, [&](Impl& s, int threads) { s.self_attention(l, post, bi, rows, r0, threads); });
    product(seqs, w.attn_proj, nullptr, att, C, x, C, nq, true);

    // Cross-attention to the condition (K/V precomputed per block).
    for_each_sequence(seqs, [&](Impl& s, int threads) {
      k::rmsnorm(x(s), w.norm_cross, s.a.get(), int(nq), C, d.norm_eps, threads);
    });
    product(seqs, w.cross_q, nullptr, a, C, qkv, C, nq);
    cross_attention(seqs, l, post, bi, int(nq));
    product(seqs, w.cross_out, nullptr, att, C, x, C, nq, true);

    // SwiGLU: x += w3 (SiLU(w1 a) ⊙ w2 a).
    for_each_sequence(seqs, [&](Impl& s, int threads) {
      k::rmsnorm(x(s), w.norm_2, s.a.get(), int(nq), C, d.norm_eps, threads);
    });
    if (nq == 1) {
      std::vector<const float*> as(seqs.size());
      std::vector<float*> gs(seqs.size());
      for (size_t i = 0; i < seqs.size(); ++i) {
        as[i] = seqs[i]->a.get();
        gs[i] = seqs[i]->g.get();
      }
      k::matvec_swiglu_batch(w.mlp_w1, w.mlp_w2, int(seqs.size()), as.data(), gs.data(), first.nt);
    } else {
      product(seqs, w.mlp_w1, nullptr, a, C, g, I, nq);
      product(seqs, w.mlp_w2, nullptr, a, C, u, I, nq);
      k::silu_mul(first.g.get(), first.u.get(), first.g.get(), nq * I);
    }
    product(seqs, w.mlp_w3, nullptr, g, I, x, C, nq, true);
    if (rows == 1) {
      for (Impl* s : seqs) {
        const int64_t t = s->levels[l].n + 1;  // keys and values in the cache after this step
        s->kv_bytes += double(dtype_row_bytes(s->kv_dtype, t * 2 * C)) + double(s->n_ctx) * 2 * C * sizeof(float);
      }
    }
  }

  const float* h_at(const LevelState& st, int64_t t, int64_t t0) const {
    const int64_t C = dc().n_embd;
    if (t < 0) return zeros.data();
    if (t < t0) return st.carry.data() + (t - (t0 - (st.shorten - 1))) * C;
    return st.x.get() + (t - t0) * C;
  }

  // Before the inner level: the groups that the chunk's `rows` new tokens complete go into
  // `group`, the carry moves on. Returns their number m and the first one's index.
  int64_t gather_groups(int l, int64_t rows, int64_t* j_first) {
    LevelState& st = levels[l];
    const int64_t C = dc().n_embd, t0 = st.n;
    const int K = st.shorten;
    *j_first = (t0 + K - 1) / K;
    const int64_t j_end = (t0 + rows - 1) / K + 1;
    const int64_t m = std::max<int64_t>(0, j_end - *j_first);
    float* group = st.group.get();
    for (int64_t jj = 0; jj < m; ++jj) {
      const int64_t j = *j_first + jj;
      for (int s = 0; s < K; ++s) {
        std::memcpy(group + (jj * K + s) * C, h_at(st, K * j - (K - 1) + s, t0), sizeof(float) * C);
      }
    }
    for (int s = 0; s < K - 1; ++s) {
      std::memcpy(carry_tmp.data() + s * C, h_at(st, t0 + rows - (K - 1) + s, t0), sizeof(float) * C);
    }
    std::copy(carry_tmp.begin(), carry_tmp.begin() + (K - 1) * C, st.carry.begin());
    return m;
  }

  // After the inner level: each new token receives its chunk of the up-sampled inner token (the
  // m new ones in `up`, older ones in last_up).
  void scatter_groups(int l, int64_t rows, int64_t j_first, int64_t m) {
    LevelState& st = levels[l];
    const int64_t C = dc().n_embd, t0 = st.n;
    const int K = st.shorten;
    const float* up = st.up.get();
    float* x = st.x.get();
    for (int64_t i = 0; i < rows; ++i) {
      const int64_t t = t0 + i, j = t / K, s = t % K;
      const float* src = j >= j_first ? up + ((j - j_first) * K + s) * C : st.last_up.data() + s * C;
      k::add(x + i * C, src, C);
    }
    if (m > 0) std::memcpy(st.last_up.data(), up + (m - 1) * K * C, sizeof(float) * K * C);
  }

  // Runs `rows` new tokens of level l, held in levels[l].x, in place, for every sequence (rows > 1:
  // one sequence). A sequence whose new token completes no inner group skips the inner level.
  static void run_level(std::span<Impl* const> seqs, int l, int64_t rows) {
    Impl& first = *seqs[0];
    const DecoderConfig& d = first.dc();
    const int64_t C = d.n_embd;
    const int half = d.head_size / 2;
    for (Impl* s : seqs) {
      LevelState& st = s->levels[l];
      const float* theta = s->model->rope_theta().data();
      for (int64_t i = 0; i < rows; ++i) {
        k::rope_table(st.ws + st.n + i, half, theta, d.rope_bf16, st.rope_cos.get() + i * half, st.rope_sin.get() + i * half);
      }
    }
    const HourglassLevel& lv = d.levels[l];
    const bool has_inner = first.levels[l].shorten > 0;
    const bool final_level = l == 0;
    for (int i = 0; i < lv.n_pre; ++i) block(seqs, l, false, i, rows, final_level && !has_inner && i == lv.n_pre - 1);
    if (has_inner) {
      const int K = first.levels[l].shorten;
      const LevelWeights& lw = first.model->weights().decoder.levels[l];
      std::vector<int64_t> j_first(seqs.size()), m(seqs.size());
      std::vector<Impl*> inner;  // the sequences that run the inner level
      for (size_t i = 0; i < seqs.size(); ++i) {
        m[i] = seqs[i]->gather_groups(l, rows, &j_first[i]);
        if (m[i] > 0) inner.push_back(seqs[i]);
      }
      if (!inner.empty()) {
        const int64_t mi = rows > 1 ? m[0] : 1;
        product(inner, lw.down_w, lw.down_b, [l](Impl& s) { return s.levels[l].group.get(); }, K * C,
                [l](Impl& s) { return s.levels[l + 1].x.get(); }, C, mi);
        run_level(inner, l + 1, mi);
        product(inner, lw.up_w, lw.up_b, [l](Impl& s) { return s.levels[l + 1].x.get(); }, C,
                [l](Impl& s) { return s.levels[l].up.get(); }, K * C, mi);
      }
      for (size_t i = 0; i < seqs.size(); ++i) seqs[i]->scatter_groups(l, rows, j_first[i], m[i]);
      for (int i = 0; i < lv.n_post; ++i) block(seqs, l, true, i, rows, final_level && i == lv.n_post - 1);
    }
    for (Impl* s : seqs) s->levels[l].n += rows;
  }

  // Runs tokens[first … first + rows) of this sequence at level 0, in chunks of at most
  // kChunkRows, and computes the logits of the last one.
  void forward(int64_t first, int64_t rows) {
    Impl* self = this;
    kv_bytes = 0.0;
    int64_t chunk = 0;
    for (int64_t done = 0; done < rows; done += chunk) {
      chunk = std::min(kChunkRows, rows - done);
      ensure_rows(chunk);
      embed(tokens.data() + first + done, chunk);
      run_level(std::span<Impl* const>(&self, 1), 0, chunk);
    }
    finish(std::span<Impl* const>(&self, 1), chunk);
  }

  // The newest token of every sequence (none sliding) through the decoder, one weight read for all.
  static void forward_last(std::span<Impl* const> seqs) {
    for (Impl* s : seqs) {
      s->kv_bytes = 0.0;
      s->embed(s->tokens.data() + s->tokens.size() - 1, 1);
    }
    run_level(seqs, 0, 1);
    finish(seqs, 1);
  }

  // Logits of the last of the chunk's `rows` rows of every sequence.
  static void finish(std::span<Impl* const> seqs, int64_t rows) {
    const DecoderConfig& d = seqs[0]->dc();
    const int C = d.n_embd;
    for (Impl* s : seqs) k::rmsnorm(s->levels[0].x.get() + (rows - 1) * C, s->model->weights().decoder.ln_f, s->a.get(), 1, C, d.norm_eps, 1);
    product(seqs, seqs[0]->model->weights().decoder.lm_head, nullptr, [](Impl& s) { return s.a.get(); }, C,
            [](Impl& s) { return s.logits.data(); }, d.vocab_size, 1);
  }

  // Appends the token; a session at a slide point rebuilds its window on its own (true), the
  // others take the plain step in forward_last (false).
  bool push_token(int32_t token) {
    const int64_t p = static_cast<int64_t>(tokens.size());
    tokens.push_back(token);
    const int64_t start = window_start(dc(), p);
    if (start == ws0) return false;
    // Slide: rebuild the window [start, p] from scratch in batched passes (§5.4).
    reset_window(start);
    forward(start, p - start + 1);
    return true;
  }

  Status check_step(int32_t token) const;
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

Result<std::shared_ptr<const ConditionKV>> encode_condition_kv(const Model& model, const Condition& condition,
                                                                int n_threads) {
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
  auto kv_of = std::make_shared<ConditionKV>();
  kv_of->model = &model;
  const int n_ctx = kv_of->n_ctx = condition.n_tokens;
  std::vector<float> kv(size_t(n_ctx) * 2 * C);  // (n_ctx, 2C) k | v
  auto make_cond = [&](const BlockWeights& w) {
    k::linear(condition.data.data(), C, w.cross_kv, nullptr, kv.data(), 2 * C, n_ctx, std::max(1, n_threads));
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
  kv_of->levels.resize(size_t(config.n_levels()));
  for (int l = 0; l < config.n_levels(); ++l) {
    const LevelWeights& lw = model.weights().decoder.levels[l];
    for (const BlockWeights& w : lw.pre) kv_of->levels[l].pre.push_back(make_cond(w));
    for (const BlockWeights& w : lw.post) kv_of->levels[l].post.push_back(make_cond(w));
  }
  return std::shared_ptr<const ConditionKV>(std::move(kv_of));
}

Status check_kv_dtype(const Model& model, DType kv_dtype) {
  if (!is_kv_dtype(kv_dtype)) {
    return usage_error(std::string("KV cache dtype ") + dtype_name(kv_dtype) +
                       ": only f32, f16 and q8_0 are supported");
  }
  const int head_size = model.config().decoder.head_size;
  if (kv_dtype == DType::q8_0 && head_size % kQ8Block != 0) {
    return usage_error("a q8_0 KV cache needs a head size that is a multiple of " + std::to_string(kQ8Block) +
                       "; this model's is " + std::to_string(head_size));
  }
  return {};
}

Result<Session> Session::create(const Model& model, const Condition& condition, int n_threads, DType kv_dtype) {
  MM_ASSIGN_OR_RETURN(std::shared_ptr<const ConditionKV> kv, encode_condition_kv(model, condition, n_threads));
  return create(model, std::move(kv), n_threads, kv_dtype);
}

Result<Session> Session::create(const Model& model, std::shared_ptr<const ConditionKV> condition, int n_threads,
                                DType kv_dtype) {
  MM_RETURN_IF_ERROR(check_kv_dtype(model, kv_dtype));
  if (!condition || condition->model != &model) return internal_error("Session::create: a condition of another model");
  const ModelConfig& config = model.config();
  const DecoderConfig& d = config.decoder;
  const int C = d.n_embd, H = d.n_head, D = d.head_size;
  auto impl = std::make_unique<Impl>();
  impl->model = &model;
  impl->nt = std::max(1, n_threads);
  impl->kv_dtype = kv_dtype;
  impl->n_ctx = condition->n_ctx;
  impl->condition = std::move(condition);
  impl->zeros.assign(size_t(C), 0.0f);
  impl->logits.assign(size_t(d.vocab_size), 0.0f);
  int max_shorten = 1;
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

Status Session::Impl::check_step(int32_t token) const {
  if (!started) return internal_error("Session::step called before begin");
  MM_RETURN_IF_ERROR(check_token(token));
  if (static_cast<int64_t>(tokens.size()) >= kMaxSequence)
    return input_error("the sequence reached the engine's limit of " + std::to_string(kMaxSequence) + " tokens");
  return {};
}

Result<std::span<const float>> Session::step(int32_t token) {
  Impl* s = impl_.get();
  MM_RETURN_IF_ERROR(s->check_step(token));
  if (!s->push_token(token)) Impl::forward_last(std::span<Impl* const>(&s, 1));
  return std::span<const float>(s->logits);
}

Status Session::step_batch(std::span<Session* const> sessions, std::span<const int32_t> tokens) {
  if (sessions.size() != tokens.size())
    return internal_error("Session::step_batch: " + std::to_string(sessions.size()) + " sessions, " +
                          std::to_string(tokens.size()) + " tokens");
  std::vector<Impl*> seqs;  // every check before any session changes
  for (size_t i = 0; i < sessions.size(); ++i) {
    Impl* s = sessions[i]->impl_.get();
    if (s->model != sessions[0]->impl_->model) return internal_error("Session::step_batch: sessions of different models");
    if (std::find(seqs.begin(), seqs.end(), s) != seqs.end())
      return internal_error("Session::step_batch: a session appears twice");
    MM_RETURN_IF_ERROR(s->check_step(tokens[i]));
    seqs.push_back(s);
  }
  std::vector<Impl*> plain;  // those that do not slide this step
  for (size_t i = 0; i < seqs.size(); ++i)
    if (!seqs[i]->push_token(tokens[i])) plain.push_back(seqs[i]);
  if (!plain.empty()) Impl::forward_last(plain);
  return {};
}

size_t Session::allocated_bytes() const { return impl_->allocated_bytes(); }

uint64_t session_bytes(const Model& model, DType kv_dtype, int64_t max_tokens) {
  const ModelConfig& config = model.config();
  const DecoderConfig& d = config.decoder;
  const uint64_t C = uint64_t(d.n_embd);
  const RowBufferSizes sizes = row_buffer_sizes(model, std::min<int64_t>(kChunkRows, d.window));  // the longest pass
  uint64_t floats = 2 * sizes.a + sizes.qkv + 2 * sizes.mlp + C /* zeros */ + uint64_t(d.vocab_size);
  uint64_t bytes = uint64_t(std::max<int64_t>(max_tokens, 0)) * 2 * sizeof(int32_t);  // tokens, as a vector grows
  int max_shorten = 1;
  for (int l = 0; l < config.n_levels(); ++l) {
    const RowBufferSizes::Level& n = sizes.levels[size_t(l)];
    const int shorten = d.levels[size_t(l)].shorten;
    max_shorten = std::max(max_shorten, shorten);
    floats += n.x + 2 * n.rope + 2 * n.group;
    if (shorten > 0) floats += uint64_t(2 * shorten - 1) * C;  // carry, last_up
    const uint64_t cache = uint64_t(dtype_row_bytes(kv_dtype, int64_t(d.n_head) * model.level_capacity(l) * d.head_size));
    const size_t blocks = model.weights().decoder.levels[size_t(l)].pre.size() + model.weights().decoder.levels[size_t(l)].post.size();
    bytes += blocks * 2 * cache;
  }
  floats += uint64_t(max_shorten) * C;  // carry_tmp
  return bytes + floats * sizeof(float);
}

uint64_t condition_kv_bytes(const Model& model, int64_t n_ctx) {
  const DecoderConfig& d = model.config().decoder;
  uint64_t blocks = 0;
  for (const LevelWeights& lw : model.weights().decoder.levels) blocks += lw.pre.size() + lw.post.size();
  return blocks * 2 * uint64_t(std::max<int64_t>(n_ctx, 0)) * uint64_t(d.n_embd) * sizeof(float);
}

std::span<const int32_t> Session::tokens() const { return impl_->tokens; }
std::span<const float> Session::logits() const { return impl_->logits; }
const Model& Session::model() const { return *impl_->model; }
int Session::n_threads() const { return impl_->nt; }
DType Session::kv_dtype() const { return impl_->kv_dtype; }
double Session::last_step_kv_bytes() const { return impl_->kv_bytes; }

}  // namespace mm
