// Kernels on f16 / bf16 / q8_0 matrices, for every instruction set this CPU has: f16 and bf16
// products equal the f32 products of the widened matrix bit for bit (matrix-vector and GEMM;
// bf16 matrix-vector products on avx512_bf16 instead match vdpbf16ps's definition), q8_0 GEMMs
// equal the widened GEMM, q8_0 matrix-vector products match their definition (quantized
// activation, integer block sums) and are the same bits with VNNI as with AVX2, and nothing
// depends on the thread count.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/kernels/reference.h"
#include "kernel_test_util.h"

namespace mm::kernels {
namespace {

using testing_util::random_vec;
using TypedTest = testing_util::IsaTest;

// A (rows, cols) matrix stored in `dtype`, and the same values widened to f32.
struct Stored {
  DType dtype;
  int64_t rows, cols;
  std::vector<unsigned char> bytes;
  std::vector<float> widened;
  Matrix view() const { return {dtype, bytes.data(), rows, cols, cols}; }
};

Stored make_stored(DType dtype, int64_t rows, int64_t cols, uint64_t seed) {
  Stored s{dtype, rows, cols, {}, {}};
  const std::vector<float> values = random_vec(size_t(rows * cols), seed);
  s.bytes.resize(size_t(*tensor_bytes(dtype, std::vector<int64_t>{rows, cols})));
  f32_to_dtype(dtype, values.data(), rows * cols, s.bytes.data());
  s.widened.resize(values.size());
  dtype_to_f32(dtype, s.bytes.data(), rows * cols, s.widened.data());
  return s;
}

TEST_P(TypedTest, RowsConvertExactly) {
  for (DType dtype : {DType::f32, DType::f16, DType::bf16, DType::q8_0}) {
    const Stored s = make_stored(dtype, 5, 96, 3);
    std::vector<float> row(96);
    for (int64_t r = 0; r < 5; ++r) {
      row_to_f32(s.view(), r, row.data());
      ASSERT_EQ(row, std::vector<float>(s.widened.begin() + r * 96, s.widened.begin() + (r + 1) * 96)) << dtype_name(dtype);
    }
  }
}

// Blocks of 32 that test the quantizers' rounding: exact halves after scaling (amax 127 gives a
// scale of 1, amax 127/8 one of 1/8), an all-zero block, subnormal and huge magnitudes, random.
std::vector<float> rounding_blocks() {
  std::vector<float> x;
  for (float unit : {1.0f, 0.125f}) {
    for (int i = 0; i < 32; ++i) x.push_back((i == 0 ? 127.0f : float(i % 2 ? -1 : 1) * (float(4 * i) + 0.5f)) * unit);
  }
  x.insert(x.end(), 32, 0.0f);
  uint64_t seed = 11;
  for (float scale : {1e-30f, 1e30f, 3.0f, 0.01f}) {
    const auto r = testing_util::random_vec(32, seed++, scale);
    x.insert(x.end(), r.begin(), r.end());
  }
  return x;
}

TEST_P(TypedTest, VectorQuantizersRoundAsTheScalarRules) {
  std::vector<float> x = rounding_blocks();
  const int k = int(x.size());
  // KV rows: row_from_f32 against f32_to_dtype, bytes equal (f16 also at its limits).
  for (DType dtype : {DType::f16, DType::q8_0}) {
    std::vector<float> src = x;
    if (dtype == DType::f16) src.insert(src.end(), {65519.0f, 65520.0f, -1e-8f, 6e-8f, 3e-8f, -0.0f, 1e-5f, 2.98e-8f});
    const size_t bytes = size_t(dtype_row_bytes(dtype, int64_t(src.size())));
    std::vector<unsigned char> got(bytes), want(bytes);
    row_from_f32(dtype, src.data(), int64_t(src.size()), got.data());
    f32_to_dtype(dtype, src.data(), int64_t(src.size()), want.data());
    ASSERT_EQ(got, want) << dtype_name(dtype);
  }
  // The activation's q8 blocks, seen through one-hot q8_0 rows: row i of the product is
  // d_w · d_x · q_i rounded the same way on every ISA, so equal bits mean equal q.
  std::vector<float> identity(size_t(k) * k, 0.0f);
  for (int i = 0; i < k; ++i) identity[size_t(i) * k + i] = 1.0f;
  std::vector<unsigned char> w(size_t(dtype_row_bytes(DType::q8_0, int64_t(k) * k)));
  f32_to_dtype(DType::q8_0, identity.data(), int64_t(k) * k, w.data());
  const Matrix wm{DType::q8_0, w.data(), k, k, k};
  std::vector<float> got(k), want(k);
  matvec(wm, x.data(), nullptr, got.data(), 1);
  set_isa(Isa::portable);
  matvec(wm, x.data(), nullptr, want.data(), 1);
  set_isa(GetParam());
  for (int i = 0; i < k; ++i) ASSERT_EQ(got[i], want[i]) << "value " << i << " = " << x[i];
}

// Short rows (prefetching path), rows with tails of every kind, long rows.
constexpr int kMatvecShapes[][2] = {{1, 1}, {37, 300}, {64, 128}, {70, 17}, {9, 1000}, {130, 1280}, {5, 33}, {11, 5120}};

TEST_P(TypedTest, HalfPrecisionMatvecEqualsWidened) {
  uint64_t seed = 10;
  for (DType dtype : {DType::f16, DType::bf16}) {
    if (dtype == DType::bf16 && GetParam() == Isa::avx512_bf16) continue;  // Bf16DotProductMatchesItsDefinition
    for (const auto& sh : kMatvecShapes) {
      const int n = sh[0], k = sh[1];
      const Stored w = make_stored(dtype, n, k, seed++);
      const auto x = random_vec(size_t(k), seed++);
      const auto bias = random_vec(size_t(n), seed++);
      std::vector<float> got(n), want(n);
      matvec(w.view(), x.data(), bias.data(), got.data(), 2);
      matvec(w.widened.data(), k, x.data(), bias.data(), want.data(), n, k, 2);
      ASSERT_EQ(got, want) << dtype_name(dtype) << " n=" << n << " k=" << k;
    }
  }
}

// vdpbf16ps on x rounded to bf16: within float summation error of the exact sum of those
// products (each lane adds k / 16 products, then 5 steps combine the lanes).
TEST_P(TypedTest, Bf16DotProductMatchesItsDefinition) {
  if (GetParam() != Isa::avx512_bf16) GTEST_SKIP() << "bf16 products are widened on " << isa_name(GetParam());
  uint64_t seed = 20;
  for (const auto& sh : kMatvecShapes) {
    const int n = sh[0], k = sh[1];
    const Stored w = make_stored(DType::bf16, n, k, seed++);
    const auto x = random_vec(size_t(k), seed++);
    std::vector<float> got(n), want(n);
    matvec(w.view(), x.data(), nullptr, got.data(), 2);
    ref::matvec_bf16_dot(reinterpret_cast<const uint16_t*>(w.bytes.data()), n, k, x.data(), want.data());
    for (int r = 0; r < n; ++r) {
      double mag = 0.0;
      for (int p = 0; p < k; ++p) mag += std::fabs(double(w.widened[size_t(r) * k + p]) * x[p]);
      const double bound = (k / 16.0 + 8.0) * 0x1p-24 * mag * 1.01 + 1e-30;
      ASSERT_NEAR(got[r], want[r], bound) << "n=" << n << " k=" << k << " row " << r;
    }
  }
}

// vpdpbusd on q + 128 sums what maddubs + madd sum: the VNNI kernels give AVX2's bits, alone and batched,
// for every weight byte including −128.
TEST_P(TypedTest, Q8VnniEqualsAvx2) {
  if (GetParam() != Isa::avx512_bf16) GTEST_SKIP() << "no VNNI kernels on " << isa_name(GetParam());
  uint64_t seed = 60;
  // Rows of up to 8 blocks (keys of a head) go four at a time: whole groups, tails, odd blocks.
  for (const auto& sh : {std::array{1, 32}, std::array{37, 320}, std::array{64, 1280}, std::array{9, 96},
                         std::array{19, 1056}, std::array{70, 128}, std::array{6, 32}, std::array{13, 256},
                         std::array{11, 224}}) {
    const int n = sh[0], k = sh[1];
    Stored w = make_stored(DType::q8_0, n, k, seed++);
    // −128, which the quantizer never writes but a file may hold, in every block.
    auto* blocks = reinterpret_cast<BlockQ8_0*>(w.bytes.data());
    for (int64_t b = 0; b < n * k / kQ8Block; ++b) blocks[b].qs[b % kQ8Block] = -128;
    std::vector<std::vector<float>> x;
    std::vector<const float*> xs;
    for (int b = 0; b < 6; ++b) x.push_back(random_vec(size_t(k), seed++, 2.0f));
    for (auto& v : x) xs.push_back(v.data());
    std::vector<std::vector<float>> y[2];
    for (int pass = 0; pass < 2; ++pass) {
      set_isa(pass == 0 ? Isa::avx2 : Isa::avx512_bf16);
      y[pass].assign(x.size() + 1, std::vector<float>(size_t(n)));
      std::vector<float*> ys;
      for (size_t b = 1; b < y[pass].size(); ++b) ys.push_back(y[pass][b].data());
      matvec(w.view(), x[0].data(), nullptr, y[pass][0].data(), 2);
      matvec_batch(w.view(), int(xs.size()), xs.data(), nullptr, ys.data(), 2);
    }
    for (size_t b = 0; b < y[0].size(); ++b) ASSERT_EQ(y[1][b], y[0][b]) << "n=" << n << " k=" << k << " output " << b;
  }
}

TEST_P(TypedTest, GemmOfEveryDtypeEqualsWidened) {
  const int shapes[][3] = {{2, 33, 64}, {13, 100, 256}, {150, 70, 512}, {37, 300, 96}, {7, 5, 32}};
  uint64_t seed = 40;
  for (DType dtype : {DType::f16, DType::bf16, DType::q8_0}) {
    for (const auto& sh : shapes) {
      const int m = sh[0], n = sh[1], k = sh[2];
      const Stored w = make_stored(dtype, n, k, seed++);
      const auto x = random_vec(size_t(m) * k, seed++);
      const auto bias = random_vec(size_t(n), seed++);
      std::vector<float> got(size_t(m) * n, 0.25f), want(size_t(m) * n, 0.25f);
      linear(x.data(), k, w.view(), bias.data(), got.data(), n, m, 2, true);
      linear(x.data(), k, w.widened.data(), k, bias.data(), want.data(), n, m, n, k, 2, true);
      ASSERT_EQ(got, want) << dtype_name(dtype) << " m=" << m << " n=" << n << " k=" << k;
    }
  }
}

TEST_P(TypedTest, Q8MatvecMatchesItsDefinition) {
  const int shapes[][2] = {{1, 32}, {37, 320}, {64, 1280}, {130, 96}, {3, 5120}};
  uint64_t seed = 70;
  for (const auto& sh : shapes) {
    const int n = sh[0], k = sh[1];
    const Stored w = make_stored(DType::q8_0, n, k, seed++);
    std::vector<float> x = random_vec(size_t(k), seed++, 3.0f);
    for (int i = 0; i < 32; ++i) x[i] = 0.0f;  // an all-zero activation block
    std::vector<float> got(n), want(n), widened(n);
    matvec(w.view(), x.data(), nullptr, got.data(), 2);
    ref::matvec_q8_0(reinterpret_cast<const BlockQ8_0*>(w.bytes.data()), n, k, x.data(), want.data());
    matvec(w.widened.data(), k, x.data(), nullptr, widened.data(), n, k, 2);
    for (int r = 0; r < n; ++r) {
      // Against the definition: float rounding of k / 32 block terms only.
      double mag = 0.0;
      for (int p = 0; p < k; ++p) mag += std::fabs(double(w.widened[size_t(r) * k + p]) * x[p]);
      ASSERT_NEAR(got[r], want[r], 1e-6 * mag + 1e-6) << "n=" << n << " k=" << k << " row " << r;
      // Against the f32 product: within the activation's quantization error (≤ d_x / 2 per value).
      double bound = 0.0;
      for (int b = 0; b < k / 32; ++b) {
        float amax = 0.0f;
        for (int i = 0; i < 32; ++i) amax = std::max(amax, std::fabs(x[b * 32 + i]));
        for (int i = 0; i < 32; ++i) bound += std::fabs(w.widened[size_t(r) * k + b * 32 + i]) * amax / 127.0 / 2.0;
      }
      ASSERT_NEAR(got[r], widened[r], bound + 1e-5 * mag + 1e-6) << "n=" << n << " k=" << k << " row " << r;
    }
  }
}

TEST_P(TypedTest, TypedSwigluEqualsItsParts) {
  const int n = 77, k = 128;
  const auto x = random_vec(k, 31);
  for (DType dtype : {DType::f16, DType::bf16, DType::q8_0}) {
    const Stored w1 = make_stored(dtype, n, k, 32), w2 = make_stored(dtype, n, k, 33);
    std::vector<float> g(n), u(n), h(n);
    matvec(w1.view(), x.data(), nullptr, g.data(), 1);
    matvec(w2.view(), x.data(), nullptr, u.data(), 1);
    silu_mul(g.data(), u.data(), g.data(), n);
    matvec_swiglu(w1.view(), w2.view(), x.data(), h.data(), 2);
    ASSERT_EQ(h, g) << dtype_name(dtype);
  }
}

TEST_P(TypedTest, ResultsDoNotDependOnThreadCount) {
  const int m = 40, n = 700, k = 640;
  const auto x = random_vec(size_t(m) * k, 81);
  for (DType dtype : {DType::f16, DType::bf16, DType::q8_0}) {
    const Stored w = make_stored(dtype, n, k, 82), w2 = make_stored(dtype, n, k, 83);
    std::vector<float> base;
    for (int threads : {1, 2, 3}) {
      std::vector<float> y(size_t(m) * n), h(n), y1(n);
      linear(x.data(), k, w.view(), nullptr, y.data(), n, m, threads);
      matvec_swiglu(w.view(), w2.view(), x.data(), h.data(), threads);
      matvec(w.view(), x.data(), nullptr, y1.data(), threads);
      y.insert(y.end(), h.begin(), h.end());
      y.insert(y.end(), y1.begin(), y1.end());
      if (base.empty()) {
        base = y;
      } else {
        ASSERT_EQ(y, base) << dtype_name(dtype) << ", " << threads << " threads";
      }
    }
  }
}

// Tall matrices are handed out in tasks of several 64-row chunks: each chunk's rows must be what
// the row kernels give for that chunk alone (a view of its 64 rows), at any thread count, so the
// size of a task never shows in the bits.
TEST_P(TypedTest, TasksOfSeveralChunksEqualChunkByChunk) {
  const int n = 2100, k = 96;  // tasks of 192 rows; the last chunk is partial (2100 = 32 · 64 + 52)
  uint64_t seed = 90;
  for (DType dtype : {DType::f32, DType::f16, DType::bf16, DType::q8_0}) {
    const Stored w = make_stored(dtype, n, k, seed++), w2 = make_stored(dtype, n, k, seed++);
    const auto x = random_vec(size_t(k), seed++);
    std::vector<float> want(n), want_h(n);
    for (int64_t r0 = 0; r0 < n; r0 += 64) {
      const int64_t len = std::min<int64_t>(64, n - r0);
      const Matrix piece{dtype, w.view().row(r0), len, k, k}, piece2{dtype, w2.view().row(r0), len, k, k};
      matvec(piece, x.data(), nullptr, want.data() + r0, 1);
      matvec_swiglu(piece, piece2, x.data(), want_h.data() + r0, 1);
    }
    for (int threads : {1, 2, 3}) {
      std::vector<float> y(n), h(n);
      matvec(w.view(), x.data(), nullptr, y.data(), threads);
      matvec_swiglu(w.view(), w2.view(), x.data(), h.data(), threads);
      ASSERT_EQ(y, want) << dtype_name(dtype) << ", " << threads << " threads";
      ASSERT_EQ(h, want_h) << "SwiGLU " << dtype_name(dtype) << ", " << threads << " threads";
    }
  }
}

// Sequences decoded together: each vector's product equals its own matvec bit for bit, for every
// dtype, batch size (tiles of 4 or 8 and their remainders, more than one pass of 16) and thread
// count, a tall matrix (tasks of several chunks), rows with tails of every kind and rows read in
// several slices (k > 512, the last slice ending in a 16-wide step, a masked tail or, for q8_0,
// whose rows are whole blocks, an odd block); with bias and accumulation, and for the fused SwiGLU.
TEST_P(TypedTest, BatchedMatvecEqualsOneVectorAtATime) {
  const int shapes[][2] = {{1, 32}, {70, 96}, {130, 1280}, {37, 320}, {200, 64}, {33, 1000}, {21, 1552}, {19, 1056}, {1100, 64}};
  uint64_t seed = 70;
  for (DType dtype : {DType::f32, DType::f16, DType::bf16, DType::q8_0}) {
    for (const auto& sh : shapes) {
      const int n = sh[0], k = sh[1];
      if (dtype == DType::q8_0 && k % 32 != 0) continue;
      const Stored w = make_stored(dtype, n, k, seed++), w2 = make_stored(dtype, n, k, seed++);
      const auto bias = random_vec(size_t(n), seed++);
      for (int batch : {1, 2, 3, 4, 5, 8, 12, 17}) {
        const size_t nb = static_cast<size_t>(batch);
        std::vector<std::vector<float>> x(nb), got(nb), want(nb);
        std::vector<const float*> xs;
        std::vector<float*> ys;
        for (int b = 0; b < batch; ++b) {
          x[b] = random_vec(size_t(k), seed++);
          got[b] = want[b] = random_vec(size_t(n), seed++);
          xs.push_back(x[b].data());
          ys.push_back(got[b].data());
          matvec(w.view(), x[b].data(), bias.data(), want[b].data(), 1, true);
        }
        for (int threads : {1, 2, 3}) {
          std::vector<std::vector<float>> out = got;
          std::vector<float*> outs;
          for (auto& o : out) outs.push_back(o.data());
          matvec_batch(w.view(), batch, xs.data(), bias.data(), outs.data(), threads, true);
          for (int b = 0; b < batch; ++b)
            ASSERT_EQ(out[b], want[b]) << dtype_name(dtype) << " n=" << n << " k=" << k << " batch " << batch
                                       << " vector " << b << ", " << threads << " threads";
          matvec_swiglu_batch(w.view(), w2.view(), batch, xs.data(), outs.data(), threads);
          for (int b = 0; b < batch; ++b) {
            std::vector<float> h_alone(static_cast<size_t>(n));
            matvec_swiglu(w.view(), w2.view(), x[b].data(), h_alone.data(), 1);
            ASSERT_EQ(out[b], h_alone) << "SwiGLU " << dtype_name(dtype) << " n=" << n << " k=" << k << " batch "
                                       << batch << " vector " << b;
          }
        }
      }
    }
  }
}

// Attention over rows of n_head heads side by side (q, k, v and out alike), scale 0.2; k, v and
// out are left to the caller.
AttentionArgs interleaved_heads(int n_q, int n_kv, int n_head, int head_dim, bool causal, const float* q) {
  AttentionArgs a;
  a.n_q = n_q;
  a.n_kv = n_kv;
  a.n_head = n_head;
  a.head_dim = head_dim;
  a.scale = 0.2f;
  a.causal = causal;
  a.q = q;
  a.q_row = a.k_row = a.v_row = a.out_row = int64_t(n_head) * head_dim;
  a.q_head = a.k_head = a.v_head = a.out_head = head_dim;
  return a;
}

// f16 keys and values give exactly what f32 keys and values holding the same values give, on the
// single-query path and the blocked (GEMM) path, and match the reference.
TEST_P(TypedTest, AttentionOnHalfKvEqualsWidened) {
  uint64_t seed = 90;
  for (int head_dim : {8, 60, 128}) {
    for (int n_q : {1, 3, 70}) {
      for (bool causal : {false, true}) {
        const int n_head = 3, n_kv = 150, row = n_head * head_dim;
        const auto q = random_vec(size_t(n_q) * row, seed++);
        const Stored k = make_stored(DType::f16, n_kv, row, seed++), v = make_stored(DType::f16, n_kv, row, seed++);
        AttentionArgs a = interleaved_heads(n_q, n_kv, n_head, head_dim, causal, q.data());
        std::vector<float> half(size_t(n_q) * row), full(size_t(n_q) * row), want(size_t(n_q) * row);
        a.kv_dtype = DType::f16;
        a.k = k.bytes.data();
        a.v = v.bytes.data();
        a.out = half.data();
        attention(a, 2);
        a.out = want.data();
        ref::attention(a);
        a.kv_dtype = DType::f32;
        a.k = k.widened.data();
        a.v = v.widened.data();
        a.out = full.data();
        attention(a, 2);
        ASSERT_EQ(half, full) << "head_dim " << head_dim << " n_q " << n_q << " causal " << causal;
        for (size_t i = 0; i < half.size(); ++i) ASSERT_NEAR(half[i], want[i], 2e-5) << i;
      }
    }
  }
}

// The rule of the decoding path's q8 query: per block of 32, d = max|x| / 127, q = round(x / d).
std::vector<float> quantized_dequantized(const float* x, int n) {
  std::vector<float> out(static_cast<size_t>(n));
  for (int b = 0; b < n; b += 32) {
    float amax = 0.0f;
    for (int i = 0; i < 32; ++i) amax = std::max(amax, std::fabs(x[b + i]));
    const float d = amax / 127.0f, inv = d != 0.0f ? 1.0f / d : 0.0f;
    for (int i = 0; i < 32; ++i) out[size_t(b + i)] = d * std::clamp(std::nearbyint(x[b + i] * inv), -127.0f, 127.0f);
  }
  return out;
}

// q8_0 keys and values: the blocked path (many queries) gives exactly what f32 K/V holding the
// widened values give; the single-query path is the reference over the widened K/V with each
// query head quantized to q8 (the integer products' definition), within float rounding; neither
// depends on the thread count.
TEST_P(TypedTest, AttentionOnQ8KvMatchesItsDefinition) {
  uint64_t seed = 190;
  for (int head_dim : {32, 128}) {
    for (int n_q : {1, 3, 70}) {
      for (bool causal : {false, true}) {
        const int n_head = 3, n_kv = 150, row = n_head * head_dim;
        const auto q = random_vec(size_t(n_q) * row, seed++);
        const Stored k = make_stored(DType::q8_0, n_kv, row, seed++), v = make_stored(DType::q8_0, n_kv, row, seed++);
        AttentionArgs a = interleaved_heads(n_q, n_kv, n_head, head_dim, causal, q.data());
        std::vector<float> got(size_t(n_q) * row), again(got.size()), want(got.size());
        a.kv_dtype = DType::q8_0;
        a.k = k.bytes.data();
        a.v = v.bytes.data();
        a.out = got.data();
        attention(a, 2);
        a.out = again.data();
        attention(a, 3);
        ASSERT_EQ(got, again) << "head_dim " << head_dim << " n_q " << n_q;
        a.kv_dtype = DType::f32;
        a.k = k.widened.data();
        a.v = v.widened.data();
        a.out = want.data();
        if (n_q >= 8) {
          attention(a, 2);
          ASSERT_EQ(got, want) << "head_dim " << head_dim << " n_q " << n_q << " causal " << causal;
          continue;
        }
        const std::vector<float> q8 = quantized_dequantized(q.data(), int(q.size()));
        a.q = q8.data();
        ref::attention(a);
        for (size_t i = 0; i < got.size(); ++i)
          ASSERT_NEAR(got[i], want[i], 2e-5) << "head_dim " << head_dim << " n_q " << n_q << " value " << i;
      }
    }
  }
}

// Sequences attending to one shared K/V (a patch's candidates and their condition): each output
// is what attention gives the sequence alone, bit for bit, for f32 and f16 K/V, head sizes with
// and without a masked last column, one key or many, any number of sequences (tiles of 4, passes
// of 16) and threads.
TEST_P(TypedTest, SharedKvAttentionEqualsEachSequenceAlone) {
  uint64_t seed = 95;
  for (DType kv_dtype : {DType::f32, DType::f16}) {
    for (int head_dim : {8, 60, 128}) {
      for (int n_kv : {1, 150, 257}) {
        const int n_head = 3, row = n_head * head_dim;
        const Stored k = make_stored(kv_dtype, n_kv, row, seed++), v = make_stored(kv_dtype, n_kv, row, seed++);
        AttentionArgs a;
        a.n_q = 1;
        a.n_kv = n_kv;
        a.n_head = n_head;
        a.head_dim = head_dim;
        a.scale = 0.3f;
        a.kv_dtype = kv_dtype;
        a.k = k.bytes.data();
        a.v = v.bytes.data();
        a.q_row = a.k_row = a.v_row = a.out_row = row;
        a.q_head = a.k_head = a.v_head = a.out_head = head_dim;
        for (int n_seq : {1, 2, 3, 5, 9, 17}) {
          std::vector<std::vector<float>> q, want, got;
          std::vector<const float*> qs;
          std::vector<float*> outs;
          for (int s = 0; s < n_seq; ++s) {
            q.push_back(random_vec(size_t(row), seed++, 2.0f));
            want.emplace_back(size_t(row));
            got.emplace_back(size_t(row), -1.0f);
            a.q = q.back().data();
            a.out = want.back().data();
            attention(a, 1);
          }
          for (int s = 0; s < n_seq; ++s) {
            qs.push_back(q[size_t(s)].data());
            outs.push_back(got[size_t(s)].data());
          }
          for (int threads : {1, 2, 3}) {
            attention_shared_kv(a, n_seq, qs.data(), outs.data(), threads);
            for (int s = 0; s < n_seq; ++s)
              ASSERT_EQ(got[size_t(s)], want[size_t(s)]) << dtype_name(kv_dtype) << " head_dim " << head_dim << " n_kv "
                                                         << n_kv << " sequence " << s << " of " << n_seq << ", "
                                                         << threads << " threads";
          }
        }
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(AllIsas, TypedTest, ::testing::Values(Isa::portable, Isa::avx2, Isa::avx512, Isa::avx512_bf16),
                         [](const auto& info) { return std::string(isa_name(info.param)); });

}  // namespace
}  // namespace mm::kernels
