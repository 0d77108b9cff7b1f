// Optimised kernels against the scalar references, for every instruction set this CPU has, and
// bitwise identical results for 1, 2 and 3 threads.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/kernels/reference.h"
#include "kernel_test_util.h"

namespace mm::kernels {
namespace {

using testing_util::random_vec;
using KernelTest = testing_util::IsaTest;


// |got - ref| <= rel * sum_k |x_k w_k| + abs: the error a float dot product of that size may make.
void expect_linear_close(const std::vector<float>& got, const std::vector<float>& ref,
                         const std::vector<float>& x, const std::vector<float>& w, int m, int n, int k) {
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < n; ++j) {
      double mag = 0.0;
      for (int t = 0; t < k; ++t) mag += std::fabs(double(x[i * k + t]) * w[j * k + t]);
      const double tol = 4e-6 * mag + 1e-6;
      ASSERT_NEAR(got[i * n + j], ref[i * n + j], tol) << "at (" << i << ", " << j << ") m=" << m << " n=" << n << " k=" << k;
    }
  }
}

// Small blocks from the heap and blocks of kMappedBytes or more from mmap: 64-byte aligned,
// writable end to end, freed by their deleter (ASan and LeakSanitizer check the heap side).
TEST(AlignedArray, SmallAndMappedBlocksAreAlignedAndWritable) {
  for (size_t n : {size_t(0), size_t(1), size_t(1000), kMappedBytes / sizeof(float) - 1, kMappedBytes / sizeof(float),
                   size_t(3) * kMappedBytes / sizeof(float) + 7}) {
    AlignedArray<float> a = aligned_array<float>(n);
    ASSERT_EQ(reinterpret_cast<uintptr_t>(a.get()) % 64, 0u) << n;
    for (size_t i = 0; i < n; ++i) a[i] = float(i);
    for (size_t i = 0; i < n; i += 4099) ASSERT_EQ(a[i], float(i)) << n;
    AlignedArray<unsigned char> b = aligned_array<unsigned char>(n);
    ASSERT_EQ(reinterpret_cast<uintptr_t>(b.get()) % 64, 0u) << n;
    if (n > 0) b[n - 1] = 7;
  }
}

TEST_P(KernelTest, LinearMatchesReference) {
  const int shapes[][3] = {{1, 1, 1}, {1, 37, 300}, {2, 33, 17}, {5, 64, 64}, {13, 100, 257},
                           {12, 32, 256}, {150, 70, 513}, {37, 3100, 40}, {300, 5, 9}};
  uint64_t seed = 1;
  for (const auto& s : shapes) {
    const int m = s[0], n = s[1], k = s[2];
    const auto x = random_vec(size_t(m) * k, seed++);
    const auto w = random_vec(size_t(n) * k, seed++);
    const auto b = random_vec(size_t(n), seed++);
    std::vector<float> ref(size_t(m) * n), got(size_t(m) * n);
    ref::linear(x.data(), w.data(), b.data(), ref.data(), m, n, k);
    linear(x.data(), k, w.data(), k, b.data(), got.data(), n, m, n, k, 2);
    expect_linear_close(got, ref, x, w, m, n, k);
    // accumulate: y = y0 + x wᵀ + b
    std::vector<float> acc(size_t(m) * n, 0.5f);
    linear(x.data(), k, w.data(), k, b.data(), acc.data(), n, m, n, k, 2, true);
    for (auto& r : ref) r += 0.5f;
    expect_linear_close(acc, ref, x, w, m, n, k);
  }
}

TEST_P(KernelTest, LinearHandlesStrides) {
  const int m = 20, n = 45, k = 70;
  const int ldx = 80, ldw = 75, ldy = 50;
  const auto x = random_vec(size_t(m) * ldx, 11);
  const auto w = random_vec(size_t(n) * ldw, 12);
  std::vector<float> y(size_t(m) * ldy, 7.0f);
  linear(x.data(), ldx, w.data(), ldw, nullptr, y.data(), ldy, m, n, k, 2);
  std::vector<float> xc(size_t(m) * k), wc(size_t(n) * k), ref(size_t(m) * n), got(size_t(m) * n);
  for (int i = 0; i < m; ++i) std::copy_n(x.data() + i * ldx, k, xc.data() + i * k);
  for (int j = 0; j < n; ++j) std::copy_n(w.data() + j * ldw, k, wc.data() + j * k);
  ref::linear(xc.data(), wc.data(), nullptr, ref.data(), m, n, k);
  for (int i = 0; i < m; ++i) {
    std::copy_n(y.data() + i * ldy, n, got.data() + i * n);
    for (int j = n; j < ldy; ++j) ASSERT_EQ(y[i * ldy + j], 7.0f) << "wrote outside the row";
  }
  expect_linear_close(got, ref, xc, wc, m, n, k);
}

TEST_P(KernelTest, GemmNnMatchesReference) {
  const int shapes[][3] = {{1, 64, 10}, {60, 128, 300}, {7, 33, 600}};
  for (const auto& s : shapes) {
    const int m = s[0], n = s[1], k = s[2];
    const auto a = random_vec(size_t(m) * k, 21);
    const auto b = random_vec(size_t(k) * n, 22);
    std::vector<float> ref(size_t(m) * n), got(size_t(m) * n);
    ref::gemm_nn(a.data(), b.data(), ref.data(), m, n, k);
    gemm_nn_serial(a.data(), k, b.data(), n, got.data(), n, m, n, k, false);
    for (size_t i = 0; i < got.size(); ++i) ASSERT_NEAR(got[i], ref[i], 2e-6 * k) << i;
  }
}

TEST_P(KernelTest, SwigluMatchesReference) {
  const int n = 77, k = 130;
  const auto x = random_vec(k, 31);
  const auto w1 = random_vec(size_t(n) * k, 32);
  const auto w2 = random_vec(size_t(n) * k, 33);
  std::vector<float> g(n), u(n), h(n);
  ref::linear(x.data(), w1.data(), nullptr, g.data(), 1, n, k);
  ref::linear(x.data(), w2.data(), nullptr, u.data(), 1, n, k);
  ref::silu(g.data(), n);
  matvec_swiglu(f32_matrix(w1.data(), n, k), f32_matrix(w2.data(), n, k), x.data(), h.data(), 2);
  for (int i = 0; i < n; ++i) ASSERT_NEAR(h[i], g[i] * u[i], 1e-5 * (1.0 + std::fabs(g[i] * u[i]))) << i;
}

TEST_P(KernelTest, NormsMatchReference) {
  const int m = 9, n = 1283;
  const auto x = random_vec(size_t(m) * n, 41, 3.0f);
  const auto w = random_vec(n, 42);
  const auto b = random_vec(n, 43);
  std::vector<float> ref(x.size()), got(x.size());
  ref::rmsnorm(x.data(), w.data(), ref.data(), m, n, 1e-5f);
  rmsnorm(x.data(), w.data(), got.data(), m, n, 1e-5f, 2);
  for (size_t i = 0; i < got.size(); ++i) ASSERT_NEAR(got[i], ref[i], 2e-6 * (1 + std::fabs(ref[i]))) << i;
  ref::layernorm(x.data(), w.data(), b.data(), ref.data(), m, n, 1e-5f);
  layernorm(x.data(), w.data(), b.data(), got.data(), m, n, 1e-5f, 2);
  for (size_t i = 0; i < got.size(); ++i) ASSERT_NEAR(got[i], ref[i], 2e-6 * (1 + std::fabs(ref[i]))) << i;
  // in place
  std::vector<float> y = x;
  rmsnorm(y.data(), w.data(), y.data(), m, n, 1e-5f, 2);
  ref::rmsnorm(x.data(), w.data(), ref.data(), m, n, 1e-5f);
  for (size_t i = 0; i < y.size(); ++i) ASSERT_NEAR(y[i], ref[i], 2e-6 * (1 + std::fabs(ref[i]))) << i;
}

TEST_P(KernelTest, ActivationsMatchReference) {
  for (int n : {1, 15, 16, 17, 1000}) {
    auto x = random_vec(n, 50 + n, 12.0f);
    auto r = x;
    auto g = x;
    softmax(x.data(), n);
    ref::softmax(r.data(), n);
    for (int i = 0; i < n; ++i) ASSERT_NEAR(x[i], r[i], 1e-6 * (1 + r[i] * n)) << "softmax " << i;
    x = g;
    r = g;
    silu(x.data(), n);
    ref::silu(r.data(), n);
    for (int i = 0; i < n; ++i) ASSERT_NEAR(x[i], r[i], 1e-6 * (1 + std::fabs(r[i]))) << "silu " << i;
    x = g;
    r = g;
    gelu(x.data(), n);
    ref::gelu(r.data(), n);
    for (int i = 0; i < n; ++i) ASSERT_NEAR(x[i], r[i], 1e-6 * (1 + std::fabs(r[i]))) << "gelu " << i;
    x = g;
    exp_inplace(x.data(), n);
    for (int i = 0; i < n; ++i) ASSERT_NEAR(x[i], std::exp(double(g[i])), 3e-7 * std::exp(double(g[i]))) << "exp " << i;
  }
  // softmax is shift invariant and sums to 1 even for large logits
  std::vector<float> big = {1000.0f, 999.0f, -1000.0f};
  softmax(big.data(), 3);
  EXPECT_NEAR(big[0] + big[1] + big[2], 1.0f, 1e-6f);
  EXPECT_NEAR(big[0], 1.0 / (1.0 + std::exp(-1.0)), 1e-6);
}

TEST_P(KernelTest, AttentionMatchesReferenceOnStridedLayouts) {
  // lit-gpt style interleaved qkv (n, n_head, 3, d) for queries/keys/values; output (n, n_head*d).
  for (int n_q : {1, 3, 8, 61, 130}) {
    for (bool causal : {false, true}) {
      const int n_head = 3, d = 40, n_kv = causal ? n_q + 17 : 150;
      const auto qkv = random_vec(size_t(n_kv) * n_head * 3 * d, 60 + n_q, 2.0f);
      AttentionArgs a;
      a.n_q = n_q;
      a.n_kv = n_kv;
      a.n_head = n_head;
      a.head_dim = d;
      a.scale = 1.0f / std::sqrt(float(d));
      a.causal = causal;
      a.q = qkv.data() + int64_t(n_kv - n_q) * n_head * 3 * d;  // the last n_q rows query
      a.q_row = n_head * 3 * d;
      a.q_head = 3 * d;
      a.k = qkv.data() + d;
      a.k_row = a.q_row;
      a.k_head = 3 * d;
      a.v = qkv.data() + 2 * d;
      a.v_row = a.q_row;
      a.v_head = 3 * d;
      std::vector<float> got(size_t(n_q) * n_head * d), ref(got.size());
      a.out_row = n_head * d;
      a.out_head = d;
      a.out = ref.data();
      ref::attention(a);
      a.out = got.data();
      attention(a, 2);
      for (size_t i = 0; i < got.size(); ++i) {
        ASSERT_NEAR(got[i], ref[i], 2e-5 * (1 + std::fabs(ref[i]))) << "n_q=" << n_q << " causal=" << causal << " i=" << i;
      }
    }
  }
}

TEST_P(KernelTest, ResultsDoNotDependOnThreadCount) {
  const int m = 50, n = 300, k = 300;
  const auto x = random_vec(size_t(m) * k, 71);
  const auto w = random_vec(size_t(n) * k, 72);
  const auto w2 = random_vec(size_t(n) * k, 73);
  std::vector<float> base, h_base;
  for (int threads : {1, 2, 3}) {
    std::vector<float> y(size_t(m) * n), h(n), y1(n);
    linear(x.data(), k, w.data(), k, nullptr, y.data(), n, m, n, k, threads);
    matvec_swiglu(f32_matrix(w.data(), n, k), f32_matrix(w2.data(), n, k), x.data(), h.data(), threads);
    matvec(w.data(), k, x.data(), nullptr, y1.data(), n, k, threads);
    h.insert(h.end(), y1.begin(), y1.end());
    // attention: many queries and one query
    for (int n_q : {1, 70}) {
      AttentionArgs a;
      a.n_q = n_q;
      a.n_kv = m;  // v is x: (m, k) rows
      a.n_head = 5;
      a.head_dim = 60;
      a.scale = 0.1f;
      a.causal = true;
      a.q = w.data();
      a.q_row = 300;
      a.q_head = 60;
      a.k = w2.data();
      a.k_row = 300;
      a.k_head = 60;
      // 100 value rows: x has only m = 50, so take rows 150 … 249 of w (q uses rows 0 … 69).
      a.v = w.data() + 150 * 300;
      a.v_row = 300;
      a.v_head = 60;
      std::vector<float> o(size_t(n_q) * 300);
      a.out = o.data();
      a.out_row = 300;
      a.out_head = 60;
      attention(a, threads);
      h.insert(h.end(), o.begin(), o.end());
    }
    if (base.empty()) {
      base = y;
      h_base = h;
    } else {
      ASSERT_EQ(y, base) << threads << " threads";
      ASSERT_EQ(h, h_base) << threads << " threads";
    }
  }
}

TEST(Rope, TableAndRotation) {
  const int dim = 8;
  std::vector<float> c(dim / 2), s(dim / 2), theta(dim / 2);
  rope_theta(dim, 10000.0f, theta.data());
  EXPECT_EQ(theta[0], 1.0f);
  EXPECT_FLOAT_EQ(theta[1], 0.1f);
  rope_table(0, dim / 2, theta.data(), false, c.data(), s.data());
  for (int i = 0; i < dim / 2; ++i) {
    EXPECT_EQ(c[i], 1.0f);
    EXPECT_EQ(s[i], 0.0f);
  }
  rope_table(3, dim / 2, theta.data(), false, c.data(), s.data());
  EXPECT_FLOAT_EQ(c[0], std::cos(3.0f));
  EXPECT_FLOAT_EQ(s[1], float(std::sin(3.0 * (1.0 / std::pow(10000.0, 2.0 / 8)))));
  std::vector<float> cb(dim / 2), sb(dim / 2);
  rope_table(3, dim / 2, theta.data(), true, cb.data(), sb.data());
  for (int i = 0; i < dim / 2; ++i) {
    EXPECT_EQ(cb[i], round_bf16(c[i]));
    EXPECT_NEAR(cb[i], c[i], 4e-3);
  }
  std::vector<float> x = {1, 2, 3, 4, 5, 6, 7, 8}, r = x;
  rope_apply(x.data(), dim, c.data(), s.data());
  ref::rope_apply(r.data(), dim, c.data(), s.data());
  for (int i = 0; i < dim; ++i) EXPECT_NEAR(x[i], r[i], 1e-6);
  EXPECT_NEAR(x[0], 1 * c[0] - 5 * s[0], 1e-6);
  EXPECT_NEAR(x[4], 1 * s[0] + 5 * c[0], 1e-6);
}

TEST(Bf16, RoundsToNearestEven) {
  EXPECT_EQ(round_bf16(1.0f), 1.0f);
  EXPECT_EQ(round_bf16(1.0f + 0x1.0p-8f), 1.0f);                  // tie → even (down)
  EXPECT_EQ(round_bf16(1.0f + 3 * 0x1.0p-8f), 1.0f + 0x1.0p-6f);  // tie → even (up)
  EXPECT_EQ(round_bf16(1.0f + 0x1.8p-8f), 1.0f + 0x1.0p-7f);      // above half → up
  EXPECT_EQ(round_bf16(-2.5f), -2.5f);
}

INSTANTIATE_TEST_SUITE_P(AllIsas, KernelTest, ::testing::Values(Isa::portable, Isa::avx2, Isa::avx512, Isa::avx512_bf16),
                         [](const ::testing::TestParamInfo<Isa>& info) { return std::string(isa_name(info.param)); });

}  // namespace
}  // namespace mm::kernels
