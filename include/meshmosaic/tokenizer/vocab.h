// The DeepMesh token vocabulary (4738 ids) and the 512^3 coordinate grid behind it, in one place.
// The model, the sampler and the pipeline include this header; nothing else defines these ids.
//
//   ids          count   meaning
//   0    .. 63     64    P   L1 "patch" cell (128^3 voxels), 16*px + 4*py + pz
//   64   .. 575   512    B   L2 "block" cell (16^3 voxels), 64 + 64*bx + 8*by + bz
//   576  .. 4671 4096    O   L3 voxel offset, 576 + 256*ox + 16*oy + oz; every O emits a vertex
//   4672 .. 4735   64    P*  4672 + P: patch token that also starts a new fan (its vertex is the centre)
//   4736            1    BOS (the generation prompt)
//   4737            1    EOS (also the pad id)
#pragma once

#include <array>
#include <cstdint>

namespace mm {

using Token = int32_t;
// Integer grid coordinate k in [0, 511] per axis (x, y, z); decoding malformed streams can give
// values outside that range (down to -16), which is why it is signed.
using GridCoord = std::array<int32_t, 3>;

namespace vocab {

inline constexpr int32_t quant_levels = 512;  // grid cells per axis
inline constexpr int32_t patch_cells = 4;     // L1 cells per axis (edge 128 voxels)
inline constexpr int32_t block_cells = 8;     // L2 cells per L1 cell and axis (edge 16)
inline constexpr int32_t offset_cells = 16;   // voxels per L2 cell and axis

// Half-open id ranges [begin, end).
inline constexpr Token patch_begin = 0;
inline constexpr Token patch_end = patch_begin + patch_cells * patch_cells * patch_cells;      // 64
inline constexpr Token block_begin = patch_end;
inline constexpr Token block_end = block_begin + block_cells * block_cells * block_cells;      // 576
inline constexpr Token offset_begin = block_end;
inline constexpr Token offset_end = offset_begin + offset_cells * offset_cells * offset_cells;  // 4672
inline constexpr Token fan_patch_begin = offset_end;
inline constexpr Token fan_patch_end = fan_patch_begin + (patch_end - patch_begin);           // 4736
inline constexpr Token bos = fan_patch_end;                                                     // 4736
inline constexpr Token eos = bos + 1;                                                           // 4737
inline constexpr int32_t vocab_size = eos + 1;                                                  // 4738

static_assert(patch_cells * block_cells * offset_cells == quant_levels);
static_assert(bos == 4736 && eos == 4737 && vocab_size == 4738);

enum class TokenType : uint8_t { patch, block, offset, fan_patch, bos, eos, invalid };

constexpr TokenType token_type(int64_t t) {
  if (t >= patch_begin && t < patch_end) return TokenType::patch;
  if (t >= block_begin && t < block_end) return TokenType::block;
  if (t >= offset_begin && t < offset_end) return TokenType::offset;
  if (t >= fan_patch_begin && t < fan_patch_end) return TokenType::fan_patch;
  if (t == bos) return TokenType::bos;
  if (t == eos) return TokenType::eos;
  return TokenType::invalid;
}

const char* token_type_name(TokenType type);

// The three token ids of one grid vertex (A.3), x most significant at every level.
struct VertexTokens {
  Token patch;   // P in [0, 64)
  Token block;   // B in [64, 576)
  Token offset;  // O in [576, 4672)
};

// k must be in [0, 511] per axis.
constexpr VertexTokens vertex_tokens(const GridCoord& k) {
  int32_t p[3], b[3], o[3];
  for (int a = 0; a < 3; ++a) {
    p[a] = k[a] / (block_cells * offset_cells);
    const int32_t rest = k[a] % (block_cells * offset_cells);
    b[a] = rest / offset_cells;
    o[a] = rest % offset_cells;
  }
  return {patch_begin + (p[0] * patch_cells + p[1]) * patch_cells + p[2],
          block_begin + (b[0] * block_cells + b[1]) * block_cells + b[2],
          offset_begin + (o[0] * offset_cells + o[1]) * offset_cells + o[2]};
}

// Python-style floor division and non-negative modulo (the decoder relies on them for malformed
// streams, A.9).
constexpr int32_t floor_div(int32_t a, int32_t b) {
  const int32_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}
constexpr int32_t floor_mod(int32_t a, int32_t b) { return a - floor_div(a, b) * b; }

// Inverse of vertex_tokens, literally as DeepMesh's decode_block: `patch` is a P id, `block` a B id
// or 0 (no block token seen yet in the segment), `offset` an O id. Axis by axis with floor
// division/modulo; the result may fall outside [0, 511] for block == 0.
constexpr GridCoord grid_from_tokens(int32_t patch, int32_t block, int32_t offset) {
  int32_t pp = patch - patch_begin;
  int32_t bb = block - block_begin;
  int32_t oo = offset - offset_begin;
  GridCoord k{};
  int32_t p_div = patch_cells * patch_cells, b_div = block_cells * block_cells,
          o_div = offset_cells * offset_cells;
  for (int a = 0; a < 3; ++a) {
    const int32_t pa = floor_div(pp, p_div);
    pp = floor_mod(pp, p_div);
    const int32_t ba = floor_div(bb, b_div);
    bb = floor_mod(bb, b_div);
    const int32_t oa = floor_div(oo, o_div);
    oo = floor_mod(oo, o_div);
    k[a] = pa * (block_cells * offset_cells) + ba * offset_cells + oa;
    p_div /= patch_cells;
    b_div /= block_cells;
    o_div /= offset_cells;
  }
  return k;
}

}  // namespace vocab
}  // namespace mm
