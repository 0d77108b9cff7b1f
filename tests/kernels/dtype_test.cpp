// f16 / bf16 / q8_0 conversions against independent double-precision references.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/kernels/dtype.h"

namespace mm {
namespace {

// Reference: the f16 value of bits h, computed from the definition.
double f16_value(uint16_t h) {
  const int sign = (h >> 15) ? -1 : 1;
  const int exp = (h >> 10) & 0x1f;
  const int mant = h & 0x3ff;
  if (exp == 0) return sign * std::ldexp(static_cast<double>(mant), -24);
  if (exp == 31) return mant ? std::numeric_limits<double>::quiet_NaN() : sign * std::numeric_limits<double>::infinity();
  return sign * std::ldexp(1.0 + mant / 1024.0, exp - 15);
}

// Reference round-to-nearest-even of a finite float to f16, by searching the representable
// neighbours in double precision.
uint16_t f16_reference(double x) {
  const uint16_t sign = std::signbit(x) ? 0x8000 : 0;
  const double a = std::fabs(x);
  if (a >= 65520.0) return sign | 0x7c00;
  // Largest f16 magnitude <= a.
  uint16_t lo = 0;
  for (int step = 1 << 14; step > 0; step >>= 1) {
    if (lo + step <= 0x7bff && f16_value(static_cast<uint16_t>(lo + step)) <= a) lo = static_cast<uint16_t>(lo + step);
  }
  const uint16_t hi = static_cast<uint16_t>(lo + 1);
  const double dlo = a - f16_value(lo), dhi = f16_value(hi) - a;
  uint16_t r = lo;
  if (dhi < dlo || (dhi == dlo && (lo & 1))) r = hi;
  return sign | r;
}

TEST(Dtype, F16AllBitPatternsRoundTrip) {
  for (uint32_t h = 0; h < 65536; ++h) {
    const uint16_t bits = static_cast<uint16_t>(h);
    const float f = f16_to_f32(bits);
    const double ref = f16_value(bits);
    if (std::isnan(ref)) {
      EXPECT_TRUE(std::isnan(f)) << h;
      EXPECT_TRUE(std::isnan(f16_to_f32(f32_to_f16(f)))) << h;
      continue;
    }
    ASSERT_EQ(static_cast<double>(f), ref) << h;
    ASSERT_EQ(f32_to_f16(f), bits) << h;
  }
}

TEST(Dtype, F16RoundingMatchesReference) {
  Rng rng(7);
  for (int i = 0; i < 200000; ++i) {
    // Random floats across the f16 range and beyond, including subnormal territory.
    const double mag = std::ldexp(rng.uniform(), static_cast<int>(rng.below(50)) - 30);
    const float f = static_cast<float>((rng.next_u64() & 1) ? -mag : mag);
    ASSERT_EQ(f32_to_f16(f), f16_reference(f)) << f;
  }
  // Exact ties: halfway between 1 and 1+2^-10 goes to even (1), the next tie up goes to odd+1.
  EXPECT_EQ(f32_to_f16(1.0f + 0x1.0p-11f), 0x3c00);
  EXPECT_EQ(f32_to_f16(1.0f + 3 * 0x1.0p-11f), 0x3c02);
  EXPECT_EQ(f32_to_f16(65504.0f), 0x7bff);
  EXPECT_EQ(f32_to_f16(65519.0f), 0x7bff);
  EXPECT_EQ(f32_to_f16(65520.0f), 0x7c00);
  EXPECT_EQ(f32_to_f16(0x1.0p-24f), 0x0001);
  EXPECT_EQ(f32_to_f16(0x1.0p-25f), 0x0000);           // tie to even (0)
  EXPECT_EQ(f32_to_f16(0x1.8p-25f), 0x0001);
  EXPECT_EQ(f32_to_f16(-std::numeric_limits<float>::infinity()), 0xfc00);
  EXPECT_EQ(f32_to_f16(-0.0f), 0x8000);
}

TEST(Dtype, F64ToF16RoundsOnceToNearestEven) {
  Rng rng(11);
  for (int i = 0; i < 200000; ++i) {
    // Full 53-bit mantissas, so values between f32 neighbours are exercised too.
    const double mag = std::ldexp(rng.uniform(), static_cast<int>(rng.below(50)) - 30);
    const double d = (rng.next_u64() & 1) ? -mag : mag;
    ASSERT_EQ(f64_to_f16(d), f16_reference(d)) << d;
  }
  // Every tie between neighbouring finite f16 values, and the doubles just either side of it.
  for (uint16_t lo = 0; lo < 0x7bff; ++lo) {
    const double mid = 0.5 * (f16_value(lo) + f16_value(static_cast<uint16_t>(lo + 1)));
    const uint16_t even = (lo & 1) ? static_cast<uint16_t>(lo + 1) : lo;
    ASSERT_EQ(f64_to_f16(mid), even) << lo;
    ASSERT_EQ(f64_to_f16(std::nextafter(mid, 0.0)), lo) << lo;
    ASSERT_EQ(f64_to_f16(std::nextafter(mid, 1e9)), lo + 1) << lo;
    ASSERT_EQ(f64_to_f16(-mid), 0x8000 | even) << lo;
  }
  // Rounding through f32 first would round twice: 1 + 2^-11 + 2^-40 is above the tie, but its
  // nearest f32 is the tie itself, which then goes to even.
  const double above_tie = 1.0 + 0x1.0p-11 + 0x1.0p-40;
  EXPECT_EQ(f64_to_f16(above_tie), 0x3c01);
  EXPECT_EQ(f32_to_f16(static_cast<float>(above_tie)), 0x3c00);
  EXPECT_EQ(f64_to_f16(65519.99), 0x7bff);
  EXPECT_EQ(f64_to_f16(65520.0), 0x7c00);
  EXPECT_EQ(f64_to_f16(1e300), 0x7c00);
  EXPECT_EQ(f64_to_f16(0x1.0p-25), 0x0000);
  EXPECT_EQ(f64_to_f16(0x1.0p-25 + 0x1.0p-60), 0x0001);
  EXPECT_EQ(f64_to_f16(1e-300), 0x0000);
  EXPECT_EQ(f64_to_f16(-0.0), 0x8000);
  EXPECT_EQ(f64_to_f16(-std::numeric_limits<double>::infinity()), 0xfc00);
  EXPECT_TRUE(std::isnan(round_to_f16(std::numeric_limits<double>::quiet_NaN())));
}

#if defined(__GNUC__) && !defined(__clang__) && defined(__FLT16_MAX__)
// The point packing used a cast to _Float16, which g++ supports on every x86-64 CPU (clang only
// with AVX-512 FP16): the portable conversion must give the same bits on every input.
TEST(Dtype, F64ToF16MatchesFloat16Cast) {
  Rng rng(13);
  const auto cast = [](double d) { return std::bit_cast<uint16_t>(static_cast<_Float16>(d)); };
  for (int i = 0; i < 2000000; ++i) {
    double d;
    if (i % 2) {
      d = std::bit_cast<double>(rng.next_u64());  // any double at all
    } else {
      const double mag = std::ldexp(rng.uniform(), static_cast<int>(rng.below(60)) - 40);
      d = (rng.next_u64() & 1) ? -mag : mag;
    }
    if (std::isnan(d)) continue;
    ASSERT_EQ(f64_to_f16(d), cast(d)) << d;
  }
  for (uint16_t lo = 0; lo < 0x7bff; ++lo) {
    const double mid = 0.5 * (f16_value(lo) + f16_value(static_cast<uint16_t>(lo + 1)));
    for (double d : {mid, std::nextafter(mid, 0.0), std::nextafter(mid, 1e9), -mid})
      ASSERT_EQ(f64_to_f16(d), cast(d)) << d;
  }
}
#endif

TEST(Dtype, Bf16) {
  EXPECT_EQ(f32_to_bf16(1.0f), 0x3f80);
  EXPECT_EQ(bf16_to_f32(0x3f80), 1.0f);
  // 1 + 2^-8 is a tie between 1 and 1 + 2^-7: to even (1).
  EXPECT_EQ(f32_to_bf16(1.0f + 0x1.0p-8f), 0x3f80);
  EXPECT_EQ(f32_to_bf16(1.0f + 3 * 0x1.0p-8f), 0x3f82);
  EXPECT_TRUE(std::isnan(bf16_to_f32(f32_to_bf16(std::numeric_limits<float>::quiet_NaN()))));
  EXPECT_TRUE(std::isinf(bf16_to_f32(f32_to_bf16(std::numeric_limits<float>::max()))));
  for (uint32_t h = 0; h < 65536; ++h) {
    const float f = bf16_to_f32(static_cast<uint16_t>(h));
    if (!std::isnan(f)) {
      ASSERT_EQ(f32_to_bf16(f), h);
    }
  }
}

TEST(Dtype, TensorBytes) {
  const std::vector<int64_t> s = {4738, 1280};
  EXPECT_EQ(*tensor_bytes(DType::f32, s), 4738u * 1280 * 4);
  EXPECT_EQ(*tensor_bytes(DType::f16, s), 4738u * 1280 * 2);
  EXPECT_EQ(*tensor_bytes(DType::q8_0, s), 4738u * 40 * 34);
  EXPECT_FALSE(tensor_bytes(DType::q8_0, std::vector<int64_t>{32, 16}).has_value());
  EXPECT_FALSE(tensor_bytes(DType::q8_0, std::vector<int64_t>{}).has_value());
  EXPECT_EQ(*tensor_bytes(DType::f32, std::vector<int64_t>{}), 4u);  // a scalar
  EXPECT_EQ(*tensor_bytes(DType::f32, std::vector<int64_t>{0, 5}), 0u);
  EXPECT_FALSE(tensor_bytes(DType::f32, std::vector<int64_t>{-1}).has_value());
  EXPECT_FALSE(tensor_bytes(DType::f32, std::vector<int64_t>{1LL << 40, 1LL << 30}).has_value());  // overflow
  EXPECT_EQ(parse_dtype("bf16"), DType::bf16);
  EXPECT_FALSE(parse_dtype("F32").has_value());
  EXPECT_STREQ(dtype_name(DType::q8_0), "q8_0");
}

TEST(Dtype, Q8RoundTripErrorBound) {
  Rng rng(3);
  const int n = 32 * 64;
  std::vector<float> x(n), back(n);
  for (int i = 0; i < n; ++i) x[i] = static_cast<float>((rng.uniform() * 2 - 1) * std::ldexp(1.0, static_cast<int>(i / 32 % 8) - 4));
  for (int i = 0; i < 32; ++i) x[i] = 0.0f;  // an all-zero block
  std::vector<unsigned char> q(static_cast<size_t>(n / 32 * kQ8BlockBytes));
  f32_to_dtype(DType::q8_0, x.data(), n, q.data());
  dtype_to_f32(DType::q8_0, q.data(), n, back.data());
  for (int b = 0; b < n / 32; ++b) {
    float amax = 0;
    for (int i = 0; i < 32; ++i) amax = std::max(amax, std::fabs(x[b * 32 + i]));
    BlockQ8_0 blk;
    std::memcpy(&blk, q.data() + b * kQ8BlockBytes, kQ8BlockBytes);
    const float d = f16_to_f32(blk.d);
    EXPECT_NEAR(d, amax / 127.0f, amax / 127.0f * 1e-3f + 1e-12f);
    // q = round(x / d32) with d32 = amax/127, but the stored scale is f16(d32): the error is
    // half a step plus |q| <= 127 times the scale's rounding error (as in GGUF's Q8_0).
    const float d32 = amax / 127.0f;
    const float bound = 0.5f * d32 + 127.0f * std::fabs(d - d32);
    for (int i = 0; i < 32; ++i) {
      EXPECT_LE(std::fabs(back[b * 32 + i] - x[b * 32 + i]), bound * (1 + 1e-5f) + 1e-30f) << b << " " << i;
    }
  }
  for (int i = 0; i < 32; ++i) EXPECT_EQ(back[i], 0.0f);
}

TEST(Dtype, ConvertArraysMatchScalars) {
  Rng rng(11);
  std::vector<float> x(1000);
  for (float& v : x) v = static_cast<float>(rng.uniform() * 10 - 5);
  std::vector<uint16_t> h(x.size());
  std::vector<float> back(x.size());
  for (DType dt : {DType::f16, DType::bf16}) {
    f32_to_dtype(dt, x.data(), static_cast<int64_t>(x.size()), h.data());
    dtype_to_f32(dt, h.data(), static_cast<int64_t>(x.size()), back.data());
    for (size_t i = 0; i < x.size(); ++i) {
      const uint16_t s = dt == DType::f16 ? f32_to_f16(x[i]) : f32_to_bf16(x[i]);
      ASSERT_EQ(h[i], s);
      ASSERT_EQ(back[i], dt == DType::f16 ? f16_to_f32(s) : bf16_to_f32(s));
    }
  }
}

}  // namespace
}  // namespace mm
