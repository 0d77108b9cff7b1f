// Element types of stored tensors (weights-format/SPEC.md §5) and conversions to and from f32.
// They live with the kernels, which compute on every one of them; the .mmw format uses the same.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string_view>

namespace mm {

enum class DType : uint8_t {
  f32 = 0,
  f16 = 1,   // IEEE binary16
  bf16 = 2,  // upper half of binary32
  q8_0 = 3,  // blocks of 32 along the last dimension: f16 scale, 32 x int8
};

inline constexpr int kQ8Block = 32;       // elements per q8_0 block
inline constexpr int kQ8BlockBytes = 34;  // 2 (f16 scale) + 32 (int8)

// One q8_0 block exactly as stored: value i = f16_to_f32(d) * qs[i].
struct BlockQ8_0 {
  uint16_t d;
  int8_t qs[kQ8Block];
};
static_assert(sizeof(BlockQ8_0) == kQ8BlockBytes, "q8_0 block must be packed");

const char* dtype_name(DType dtype);                 // "f32", "f16", "bf16", "q8_0"
std::optional<DType> parse_dtype(std::string_view name);

// Byte size of a tensor of this dtype and shape (outer to inner), or nullopt when the shape
// cannot be stored in the dtype (q8_0 needs rank >= 1 and the last dimension a multiple of 32)
// or a dimension is negative or the size overflows.
std::optional<uint64_t> tensor_bytes(DType dtype, std::span<const int64_t> shape);

// Bytes of n consecutive elements of a row (for q8_0, n is a multiple of 32).
constexpr int64_t dtype_row_bytes(DType dtype, int64_t n) {
  return dtype == DType::f32 ? 4 * n : dtype == DType::q8_0 ? n / kQ8Block * kQ8BlockBytes : 2 * n;
}

// Scalar conversions. f32 -> f16/bf16 round to nearest even; NaN stays NaN; f16 overflow -> inf.
float f16_to_f32(uint16_t h);
uint16_t f32_to_f16(float f);
float bf16_to_f32(uint16_t h);
uint16_t f32_to_bf16(float f);
// f64 -> f16 rounded once, to nearest even (going through f32 would round twice); same NaN and
// overflow rules as f32_to_f16. What a cast of a double to _Float16 gives, without needing the type.
uint16_t f64_to_f16(double d);
// d rounded to the nearest f16 value, returned as f32 (the point-cloud packing, spec B.1).
inline float round_to_f16(double d) { return f16_to_f32(f64_to_f16(d)); }

// n elements of `dtype` at src -> n floats at dst (for q8_0, n is a multiple of 32 and src
// holds n/32 blocks). Any alignment of src is fine.
void dtype_to_f32(DType dtype, const void* src, int64_t n, float* dst);
// n floats -> n elements of `dtype` (same rule for q8_0: scale = max|x| / 127 per block).
void f32_to_dtype(DType dtype, const float* src, int64_t n, void* dst);

}  // namespace mm
