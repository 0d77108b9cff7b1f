// CPU kernels of the inference engine: matrix products, norms, RoPE, softmax, activations,
// attention. Activations are f32; weights are read in their stored dtype (f32, f16, bf16, q8_0).
//
// Conventions (stated once, used by every kernel):
// - Matrices are row-major, last index fastest; shapes are written outer-to-inner, e.g. (m, k).
// - A Linear weight is stored (out, in) as in PyTorch, so `linear` computes y = x · wᵀ + b.
//   Weights are read in place (from the mmap) through a typed `Matrix` view; the GEMM converts
//   to f32 while it packs its panels (never a widened copy of a whole matrix). f16 and bf16 rows
//   are widened in registers and summed in the f32 order, so their products equal, bit for bit,
//   those of the same matrix widened to f32. q8_0 products quantize the activation once per call
//   to blocks of 32 (one f32 scale, 32 int8) and sum integer dot products per block.
// - Every kernel that takes `n_threads` opens its own OpenMP parallel region. Work is split so that
//   each output element is computed by exactly one thread in a fixed order: results are bitwise
//   identical for any thread count.
// - The instruction set (AVX-512 with VNNI and BF16, AVX-512, AVX2+FMA+F16C or portable C++) is
//   chosen at run time from what the CPU supports; `set_isa` lets tests and benchmarks force a lower
//   one. The scalar references the optimised kernels are tested against live in reference.h.
// - On AVX-512 with VNNI and BF16, q8_0 block dots use vpdpbusd (the same integer sums, so the same
//   bits as AVX2's maddubs/madd), and bf16 matrix-vector products use vdpbf16ps on the activation
//   rounded to bf16: those are not the widened f32 products (see matvec).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>

#include "meshmosaic/kernels/dtype.h"

namespace mm::kernels {

// ---- buffers ----------------------------------------------------------------------------------------

// Arrays aligned to 64 bytes (a cache line, one AVX-512 register): activations the products
// read with aligned loads, and no load splits across two lines (on a Zen 5 VM, batched f32
// products ran 1.3x faster on aligned vectors than on vectors 16 bytes off). Blocks of
// kMappedBytes or more are mapped from the OS on their own and unmapped when freed: their pages
// become resident only when written and leave with the block. (From the allocator's heap,
// sessions' KV caches freed and allocated anew kept their touched pages: a replay with eight
// patches in parallel peaked at 7.4 GiB against 3.7.) Allocation failure throws std::bad_alloc.
constexpr size_t kMappedBytes = size_t(1) << 20;
void* aligned_allocate(size_t bytes);
void aligned_free(void* p, size_t bytes);
template <class T>
struct AlignedDelete {
  size_t bytes = 0;
  void operator()(T* p) const { aligned_free(p, bytes); }
};
template <class T>
using AlignedArray = std::unique_ptr<T[], AlignedDelete<T>>;
// n uninitialised elements (T trivial).
template <class T>
AlignedArray<T> aligned_array(size_t n) {
  const size_t bytes = n * sizeof(T);
  return AlignedArray<T>(static_cast<T*>(aligned_allocate(bytes)), AlignedDelete<T>{bytes});
}

// Ordered: each level has every kernel of the levels below it. avx512: F, VL, DQ, BW;
// avx512_bf16 adds VNNI and BF16 (Zen 4 and later, Sapphire Rapids, Cooper Lake).
enum class Isa { portable = 0, avx2 = 1, avx512 = 2, avx512_bf16 = 3 };
inline bool has_avx512(Isa isa) { return static_cast<int>(isa) >= static_cast<int>(Isa::avx512); }

// The best instruction set this CPU and build support.
Isa best_isa();
// The instruction set the kernels use now (best_isa() unless set_isa lowered it).
Isa active_isa();
// Forces an instruction set (clamped to best_isa()). Not thread-safe; call before computing.
void set_isa(Isa isa);
const char* isa_name(Isa isa);
// The instruction set isa_name calls `name`; false for any other name.
bool isa_from_name(const char* name, Isa* isa);

// ---- typed matrices ------------------------------------------------------------------------------

// A read-only (rows, cols) matrix of any dtype; row r starts row_stride elements after row r − 1
// (for q8_0, cols and row_stride are multiples of 32: rows are whole blocks).
struct Matrix {
  DType dtype = DType::f32;
  const void* data = nullptr;
  int64_t rows = 0, cols = 0, row_stride = 0;

  explicit operator bool() const { return data != nullptr; }
  int64_t row_bytes() const { return dtype_row_bytes(dtype, row_stride); }
  const void* row(int64_t r) const { return static_cast<const char*>(data) + r * row_bytes(); }
  // The data when the dtype is f32, else nullptr.
  const float* f32() const { return dtype == DType::f32 ? static_cast<const float*>(data) : nullptr; }
  // Bytes a full pass over the matrix reads.
  int64_t n_bytes() const { return rows * dtype_row_bytes(dtype, cols); }
};

// A view of f32 data; row_stride 0 means cols.
inline Matrix f32_matrix(const float* data, int64_t rows, int64_t cols, int64_t row_stride = 0) {
  return {DType::f32, data, rows, cols, row_stride ? row_stride : cols};
}

// Row r of w as cols floats (embedding lookups, learned queries).
void row_to_f32(const Matrix& w, int64_t r, float* out);
// n floats as n values of `dtype` at dst (the KV cache's rows): f32_to_dtype's values, bit for
// bit for finite values (for q8_0, n a multiple of 32).
void row_from_f32(DType dtype, const float* src, int64_t n, void* dst);

// ---- matrix products ------------------------------------------------------------------------------

// y (m, n) = x (m, k) · wᵀ + bias, with w (n, k) [a Linear weight] and bias (n) or null.
// Row strides ldx, ldy are in elements. With `accumulate`, y += x · wᵀ + bias instead.
// m == 1 goes to `matvec`; otherwise a packed, cache-blocked GEMM.
void linear(const float* x, int64_t ldx, const Matrix& w, const float* bias, float* y, int64_t ldy,
            int m, int n_threads, bool accumulate = false);
// The same on an f32 weight w (n, k) with row stride ldw.
inline void linear(const float* x, int64_t ldx, const float* w, int64_t ldw, const float* bias, float* y,
                   int64_t ldy, int m, int n, int k, int n_threads, bool accumulate = false) {
  linear(x, ldx, f32_matrix(w, n, k, ldw), bias, y, ldy, m, n_threads, accumulate);
}

// y (n) = w (n, k) · x (k) + bias. Memory-bound: streams w once, parallel over rows.
void matvec(const Matrix& w, const float* x, const float* bias, float* y, int n_threads,
            bool accumulate = false);
inline void matvec(const float* w, int64_t ldw, const float* x, const float* bias, float* y, int n, int k,
                   int n_threads, bool accumulate = false) {
  matvec(f32_matrix(w, n, k, ldw), x, bias, y, n_threads, accumulate);
}

// Fused SwiGLU of one vector: h (n) = SiLU(w1 · x) ⊙ (w2 · x), w1 and w2 (n, k) of one dtype.
void matvec_swiglu(const Matrix& w1, const Matrix& w2, const float* x, float* h, int n_threads);

// The same for n_vectors vectors at once (sequences decoded together): y[s] = w · x[s] + bias for
// s < n_vectors, each row of w read from memory once for all of them (up to 16 per pass). Each
// y[s] equals, bit for bit, what matvec / matvec_swiglu gives for x[s] alone, at any batch size
// and thread count. x[s] (k) and y[s] (n) are separate buffers.
void matvec_batch(const Matrix& w, int n_vectors, const float* const* x, const float* bias, float* const* y,
                  int n_threads, bool accumulate = false);
void matvec_swiglu_batch(const Matrix& w1, const Matrix& w2, int n_vectors, const float* const* x, float* const* h,
                         int n_threads);

// Single-threaded GEMMs for use inside a caller's parallel region (one call per thread).
// c (m, n) [+]= a (m, k) · bᵀ with b (n, k)            ["nt": b is a Linear weight / key matrix]
void gemm_nt_serial(const float* a, int64_t lda, const float* b, int64_t ldb, const float* bias,
                    float* c, int64_t ldc, int m, int n, int k, bool accumulate);
// c (m, n) [+]= a (m, k) · b with b (k, n)              ["nn": b is a value matrix]
void gemm_nn_serial(const float* a, int64_t lda, const float* b, int64_t ldb, float* c, int64_t ldc,
                    int m, int n, int k, bool accumulate);
// The same with b of any dtype: b (n, k) for nt; b (k, n) in f32, f16 or bf16 for nn.
void gemm_nt_serial(const float* a, int64_t lda, const Matrix& b, const float* bias, float* c, int64_t ldc, int m,
                    bool accumulate);
void gemm_nn_serial(const float* a, int64_t lda, const Matrix& b, float* c, int64_t ldc, int m, bool accumulate);

// ---- row-wise ops (x, y: (m, n) with row stride n; in place allowed) -------------------------------

// y = x / sqrt(mean(x²) + eps) · weight
void rmsnorm(const float* x, const float* weight, float* y, int m, int n, float eps, int n_threads);
// y = (x − mean) / sqrt(var + eps) · weight + bias, biased variance
void layernorm(const float* x, const float* weight, const float* bias, float* y, int m, int n,
               float eps, int n_threads);
// In-place softmax of one row of n values.
void softmax(float* x, int n);
// In place over n values.
void silu(float* x, int64_t n);
void gelu(float* x, int64_t n);  // exact (erf) form
// h = SiLU(a) ⊙ b over n values (h may alias a).
void silu_mul(const float* a, const float* b, float* h, int64_t n);
// y += x over n values.
void add(float* y, const float* x, int64_t n);

// exp of n values (vectorised, |relative error| < 2e-7 on the softmax range).
void exp_inplace(float* x, int64_t n);

// ---- RoPE ---------------------------------------------------------------------------------------------

// RoPE frequencies, GPT-NeoX "rotate halves" over `dim` features:
// theta_i = float(1 / base^(2i / dim)) evaluated in double, i < dim / 2.
void rope_theta(int dim, float base, float* theta_out);
// cos/sin for one position: angle_i = float(pos) · theta_i in float (as DeepMesh builds its
// tables), cos/sin evaluated in double and rounded to float, then to bfloat16 if `round_bf16`.
// cos_out, sin_out: (half) with half = dim / 2.
void rope_table(int64_t pos, int half, const float* theta, bool round_bf16, float* cos_out, float* sin_out);
// Rotates one head vector x (dim) in place: x1 = x[:dim/2], x2 = x[dim/2:],
// out = [x1·cos − x2·sin, x1·sin + x2·cos].
void rope_apply(float* x, int dim, const float* cos_t, const float* sin_t);

// Rounds a float to the nearest bfloat16 (ties to even), returned as float.
float round_bf16(float x);

// ---- attention ----------------------------------------------------------------------------------------

// Multi-head scaled dot-product attention over strided layouts, so interleaved q/k/v projections
// (lit-gpt, Michelangelo) and per-head caches are read in place:
//   q(i, h) = q + i·q_row + h·q_head  (head_dim values), same for k, v, out.
// Query i attends to keys j < n_kv when not causal, to j ≤ i + (n_kv − n_q) when causal
// (bottom-right aligned: the last query sees every key). Keys and values are f32, f16 or q8_0
// (kv_dtype; strides in elements, for q8_0 multiples of 32, as is head_dim). An f16 K/V gives
// exactly what f32 K/V holding the same (f16-rounded) values gives; so does a q8_0 K/V with more
// than a few queries (the blocked path), while a single query (decoding) is quantized to q8 per
// block of 32 for integer dot products with the keys, as q8_0 weights' products do (values are
// always widened exactly).
struct AttentionArgs {
  int n_q = 0;
  int n_kv = 0;
  int n_head = 0;
  int head_dim = 0;
  float scale = 1.0f;
  bool causal = false;
  const float* q = nullptr;
  int64_t q_row = 0, q_head = 0;
  DType kv_dtype = DType::f32;
  const void* k = nullptr;
  int64_t k_row = 0, k_head = 0;
  const void* v = nullptr;
  int64_t v_row = 0, v_head = 0;
  float* out = nullptr;
  int64_t out_row = 0, out_head = 0;
};
void attention(const AttentionArgs& args, int n_threads);

// One query of each of n_seq sequences attending to the same keys and values (the condition that
// the candidates of a patch share): sequence s's query is q[s] and its output out[s], laid out by
// head as args.q and args.out are (args.q and args.out are not read); args.n_q is 1 and the rest
// as in `attention`. On AVX-512 each head's keys and values are read once for all the sequences;
// every output equals what `attention` gives the sequence alone, bit for bit.
void attention_shared_kv(const AttentionArgs& args, int n_seq, const float* const* q, float* const* out, int n_threads);

}  // namespace mm::kernels
