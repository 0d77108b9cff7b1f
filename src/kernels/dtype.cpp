#include "meshmosaic/kernels/dtype.h"

#include <bit>
#include <cmath>
#include <cstring>

namespace mm {

const char* dtype_name(DType dtype) {
  switch (dtype) {
    case DType::f32: return "f32";
    case DType::f16: return "f16";
    case DType::bf16: return "bf16";
    case DType::q8_0: return "q8_0";
  }
  return "?";
}

std::optional<DType> parse_dtype(std::string_view name) {
  if (name == "f32") return DType::f32;
  if (name == "f16") return DType::f16;
  if (name == "bf16") return DType::bf16;
  if (name == "q8_0") return DType::q8_0;
  return std::nullopt;
}

std::optional<uint64_t> tensor_bytes(DType dtype, std::span<const int64_t> shape) {
  uint64_t n = 1;
  for (int64_t d : shape) {
    if (d < 0) return std::nullopt;
    if (__builtin_mul_overflow(n, static_cast<uint64_t>(d), &n)) return std::nullopt;
  }
  uint64_t bytes = 0;
  switch (dtype) {
    case DType::f32:
      if (__builtin_mul_overflow(n, uint64_t{4}, &bytes)) return std::nullopt;
      return bytes;
    case DType::f16:
    case DType::bf16:
      if (__builtin_mul_overflow(n, uint64_t{2}, &bytes)) return std::nullopt;
      return bytes;
    case DType::q8_0:
      if (shape.empty() || shape.back() % kQ8Block != 0) return std::nullopt;
      if (__builtin_mul_overflow(n / kQ8Block, uint64_t{kQ8BlockBytes}, &bytes)) return std::nullopt;
      return bytes;
  }
  return std::nullopt;
}

float f16_to_f32(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
  const uint32_t exp = (h >> 10) & 0x1fu;
  uint32_t mant = h & 0x3ffu;
  uint32_t bits;
  if (exp == 0x1f) {
    bits = sign | 0x7f800000u | (mant << 13);  // inf / NaN (payload kept)
  } else if (exp != 0) {
    bits = sign | ((exp + 112) << 23) | (mant << 13);
  } else if (mant == 0) {
    bits = sign;
  } else {
    // Subnormal: normalise the mantissa.
    int e = -1;
    do {
      ++e;
      mant <<= 1;
    } while ((mant & 0x400u) == 0);
    bits = sign | (static_cast<uint32_t>(112 - e) << 23) | ((mant & 0x3ffu) << 13);
  }
  return std::bit_cast<float>(bits);
}

uint16_t f32_to_f16(float f) {
  const uint32_t x = std::bit_cast<uint32_t>(f);
  const uint16_t sign = static_cast<uint16_t>((x >> 16) & 0x8000u);
  const uint32_t a = x & 0x7fffffffu;
  if (a >= 0x7f800000u) {  // inf or NaN; a NaN stays a (quiet) NaN
    return static_cast<uint16_t>(sign | 0x7c00u | (a > 0x7f800000u ? 0x200u | ((a >> 13) & 0x3ffu) : 0u));
  }
  if (a >= 0x477ff000u) return static_cast<uint16_t>(sign | 0x7c00u);  // >= 65520 rounds to inf
  if (a < 0x38800000u) {  // below 2^-14: f16 subnormal or zero
    const uint32_t e = a >> 23;
    if (e < 102) return sign;  // < 2^-25 rounds to zero
    const uint32_t m = (a & 0x7fffffu) | 0x800000u;
    const uint32_t shift = 126 - e;  // 14 .. 24
    uint32_t r = m >> shift;
    const uint32_t rem = m & ((1u << shift) - 1);
    const uint32_t half = 1u << (shift - 1);
    if (rem > half || (rem == half && (r & 1u))) ++r;
    return static_cast<uint16_t>(sign | r);
  }
  uint32_t r = (a >> 13) - (112u << 10);
  const uint32_t rem = a & 0x1fffu;
  if (rem > 0x1000u || (rem == 0x1000u && (r & 1u))) ++r;  // may carry into the exponent: correct
  return static_cast<uint16_t>(sign | r);
}

uint16_t f64_to_f16(double d) {
  const uint64_t x = std::bit_cast<uint64_t>(d);
  const uint16_t sign = static_cast<uint16_t>((x >> 48) & 0x8000u);
  const uint64_t a = x & 0x7fffffffffffffffull;
  if (a >= 0x7ff0000000000000ull) {  // inf or NaN; a NaN stays a (quiet) NaN
    return static_cast<uint16_t>(sign | 0x7c00u | (a > 0x7ff0000000000000ull ? 0x200u | ((a >> 42) & 0x3ffu) : 0u));
  }
  if (a >= 0x40effe0000000000ull) return static_cast<uint16_t>(sign | 0x7c00u);  // >= 65520 rounds to inf
  if (a < 0x3f10000000000000ull) {  // below 2^-14: f16 subnormal or zero
    const uint64_t e = a >> 52;
    if (e < 998) return sign;  // < 2^-25 (shift >= 54): rounds to zero
    const uint64_t m = (a & 0xfffffffffffffull) | 0x10000000000000ull;
    const uint64_t shift = 1051 - e;  // 43 .. 53: units of 2^-24
    uint64_t r = m >> shift;
    const uint64_t rem = m & ((1ull << shift) - 1);
    const uint64_t half = 1ull << (shift - 1);
    if (rem > half || (rem == half && (r & 1u))) ++r;
    return static_cast<uint16_t>(sign | r);
  }
  uint64_t r = (a >> 42) - (1008ull << 10);  // rebias the exponent: 1023 - 15
  const uint64_t rem = a & 0x3ffffffffffull;
  if (rem > 0x20000000000ull || (rem == 0x20000000000ull && (r & 1u))) ++r;  // a carry is correct
  return static_cast<uint16_t>(sign | r);
}

float bf16_to_f32(uint16_t h) { return std::bit_cast<float>(static_cast<uint32_t>(h) << 16); }

uint16_t f32_to_bf16(float f) {
  const uint32_t x = std::bit_cast<uint32_t>(f);
  if ((x & 0x7fffffffu) > 0x7f800000u) return static_cast<uint16_t>((x >> 16) | 0x40u);  // quiet NaN
  return static_cast<uint16_t>((x + 0x7fffu + ((x >> 16) & 1u)) >> 16);
}

void dtype_to_f32(DType dtype, const void* src, int64_t n, float* dst) {
  const auto* bytes = static_cast<const unsigned char*>(src);
  switch (dtype) {
    case DType::f32:
      std::memcpy(dst, src, static_cast<size_t>(n) * 4);
      return;
    case DType::f16:
    case DType::bf16:
      for (int64_t i = 0; i < n; ++i) {
        uint16_t h;
        std::memcpy(&h, bytes + 2 * i, 2);
        dst[i] = dtype == DType::f16 ? f16_to_f32(h) : bf16_to_f32(h);
      }
      return;
    case DType::q8_0:
      for (int64_t b = 0; b < n / kQ8Block; ++b) {
        BlockQ8_0 blk;
        std::memcpy(&blk, bytes + b * kQ8BlockBytes, kQ8BlockBytes);
        const float d = f16_to_f32(blk.d);
        for (int i = 0; i < kQ8Block; ++i) dst[b * kQ8Block + i] = d * static_cast<float>(blk.qs[i]);
      }
      return;
  }
}

void f32_to_dtype(DType dtype, const float* src, int64_t n, void* dst) {
  auto* bytes = static_cast<unsigned char*>(dst);
  switch (dtype) {
    case DType::f32:
      std::memcpy(dst, src, static_cast<size_t>(n) * 4);
      return;
    case DType::f16:
    case DType::bf16:
      for (int64_t i = 0; i < n; ++i) {
        const uint16_t h = dtype == DType::f16 ? f32_to_f16(src[i]) : f32_to_bf16(src[i]);
        std::memcpy(bytes + 2 * i, &h, 2);
      }
      return;
    case DType::q8_0:
      for (int64_t b = 0; b < n / kQ8Block; ++b) {
        const float* x = src + b * kQ8Block;
        float amax = 0.0f;
        for (int i = 0; i < kQ8Block; ++i) amax = std::fmax(amax, std::fabs(x[i]));
        const float d = amax / 127.0f;
        const float id = d != 0.0f ? 1.0f / d : 0.0f;
        BlockQ8_0 blk;
        blk.d = f32_to_f16(d);
        for (int i = 0; i < kQ8Block; ++i) blk.qs[i] = static_cast<int8_t>(std::lround(x[i] * id));
        std::memcpy(bytes + b * kQ8BlockBytes, &blk, kQ8BlockBytes);
      }
      return;
  }
}

}  // namespace mm
