// Vocabulary ranges, the three-level decomposition and DeepMesh's quantization (A.2-A.4).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "meshmosaic/core/random.h"
#include "meshmosaic/arch/config.h"
#include "meshmosaic/tokenizer/tokenizer.h"

namespace mm {
namespace {

using vocab::TokenType;

TEST(Vocab, RangesAndTypes) {
  EXPECT_EQ(vocab::patch_end, 64);
  EXPECT_EQ(vocab::block_begin, 64);
  EXPECT_EQ(vocab::block_end, 576);
  EXPECT_EQ(vocab::offset_end, 4672);
  EXPECT_EQ(vocab::fan_patch_begin, 4672);
  EXPECT_EQ(vocab::fan_patch_end, 4736);
  EXPECT_EQ(vocab::bos, 4736);
  EXPECT_EQ(vocab::eos, 4737);
  EXPECT_EQ(vocab::vocab_size, 4738);
  EXPECT_EQ(vocab::token_type(0), TokenType::patch);
  EXPECT_EQ(vocab::token_type(63), TokenType::patch);
  EXPECT_EQ(vocab::token_type(64), TokenType::block);
  EXPECT_EQ(vocab::token_type(575), TokenType::block);
  EXPECT_EQ(vocab::token_type(576), TokenType::offset);
  EXPECT_EQ(vocab::token_type(4671), TokenType::offset);
  EXPECT_EQ(vocab::token_type(4672), TokenType::fan_patch);
  EXPECT_EQ(vocab::token_type(4735), TokenType::fan_patch);
  EXPECT_EQ(vocab::token_type(4736), TokenType::bos);
  EXPECT_EQ(vocab::token_type(4737), TokenType::eos);
  EXPECT_EQ(vocab::token_type(4738), TokenType::invalid);
  EXPECT_EQ(vocab::token_type(-1), TokenType::invalid);
  EXPECT_STREQ(vocab::token_type_name(TokenType::fan_patch), "fan patch");
}

TEST(Vocab, ModelConfigDefaultsAgree) {
  const VocabConfig v;
  EXPECT_EQ(v.n_patch, vocab::patch_end - vocab::patch_begin);
  EXPECT_EQ(v.n_block, vocab::block_end - vocab::block_begin);
  EXPECT_EQ(v.n_offset, vocab::offset_end - vocab::offset_begin);
  EXPECT_EQ(v.bos, vocab::bos);
  EXPECT_EQ(v.eos, vocab::eos);
  EXPECT_EQ(v.quant_levels, vocab::quant_levels);
  EXPECT_EQ(DecoderConfig().vocab_size, vocab::vocab_size);
}

TEST(Vocab, TetrahedronVertexTokens) {
  // A.13: w0 = (12,12,12) -> P 0, B 64, O 3852; w1 = (12,12,499) -> P 3, B 71, O 3843.
  const vocab::VertexTokens a = vocab::vertex_tokens({12, 12, 12});
  EXPECT_EQ(a.patch, 0);
  EXPECT_EQ(a.block, 64);
  EXPECT_EQ(a.offset, 3852);
  const vocab::VertexTokens b = vocab::vertex_tokens({12, 12, 499});
  EXPECT_EQ(b.patch, 3);
  EXPECT_EQ(b.block, 71);
  EXPECT_EQ(b.offset, 3843);
}

TEST(Vocab, DecompositionInvertsOnTheWholeGridPerAxis) {
  // Every value on each axis, with the other two axes at varied values.
  for (int axis = 0; axis < 3; ++axis) {
    for (int32_t c = 0; c < 512; ++c) {
      for (int32_t other : {0, 15, 16, 127, 128, 300, 511}) {
        GridCoord k = {other, 511 - other, (other * 7) % 512};
        k[axis] = c;
        const vocab::VertexTokens t = vocab::vertex_tokens(k);
        ASSERT_EQ(vocab::token_type(t.patch), TokenType::patch);
        ASSERT_EQ(vocab::token_type(t.block), TokenType::block);
        ASSERT_EQ(vocab::token_type(t.offset), TokenType::offset);
        ASSERT_EQ(vocab::grid_from_tokens(t.patch, t.block, t.offset), k);
      }
    }
  }
}

TEST(Vocab, FloorDivisionAndModulo) {
  EXPECT_EQ(vocab::floor_div(-64, 64), -1);
  EXPECT_EQ(vocab::floor_div(-1, 64), -1);
  EXPECT_EQ(vocab::floor_div(-65, 64), -2);
  EXPECT_EQ(vocab::floor_mod(-64, 64), 0);
  EXPECT_EQ(vocab::floor_mod(-1, 64), 63);
  EXPECT_EQ(vocab::floor_div(7, 1), 7);
  EXPECT_EQ(vocab::floor_mod(7, 1), 0);
  // An offset with no block token seen (block state 0): Bb = -64 gives x block -1, and the floor
  // modulo leaves 0 for y and z.
  EXPECT_EQ(vocab::grid_from_tokens(5, 0, 576 + 3), (GridCoord{-16, 128, 128 + 3}));
}

TEST(Quantize, HalfToEvenAndClamping) {
  EXPECT_EQ(discretize(0.0), 256);   // 255.5 -> 256
  EXPECT_EQ(discretize(0.5), 384);   // 383.5 -> 384
  EXPECT_EQ(discretize(-0.5), 128);  // 127.5 -> 128
  EXPECT_EQ(discretize(-1.0 + 2.0 / 512), 0);  // 0.5 -> 0 (even), not 1
  EXPECT_EQ(discretize(-1.0 + 4.0 / 512), 2);  // 1.5 -> 2
  EXPECT_EQ(discretize(-1.0 + 6.0 / 512), 2);  // 2.5 -> 2
  EXPECT_EQ(discretize(-1.0), 0);
  EXPECT_EQ(discretize(-7.0), 0);
  EXPECT_EQ(discretize(1.0), 511);
  EXPECT_EQ(discretize(1e300), 511);
  EXPECT_EQ(discretize(std::numeric_limits<double>::infinity()), 511);
  EXPECT_EQ(discretize(-std::numeric_limits<double>::infinity()), 0);
  EXPECT_EQ(discretize(std::numeric_limits<double>::quiet_NaN()), 0);
  EXPECT_EQ(discretize(0.94999905), 499);
  EXPECT_EQ(discretize(-0.94999905), 12);
  // Other grid sizes follow the same formula.
  EXPECT_EQ(discretize(0.0, 128), 64);  // 63.5 -> 64
}

TEST(Quantize, CellCentresAreExactFloat32AndRoundTrip) {
  EXPECT_EQ(undiscretize(12), -0.951171875f);
  EXPECT_EQ(undiscretize(499), 0.951171875f);
  for (int32_t k = 0; k < 512; ++k) {
    const float c = undiscretize(k);
    ASSERT_EQ(c, static_cast<float>(2 * k - 511) / 512.0f);
    ASSERT_EQ(discretize(static_cast<double>(c)), k);
  }
  for (int32_t k = -16; k < 0; ++k) ASSERT_EQ(undiscretize(k), static_cast<float>(2 * k - 511) / 512.0f);
}

TEST(Quantize, MatchesAnExactRationalComputation) {
  // rint in double, compared with the exactly rounded value computed with long double headroom
  // away from ties: whenever ((t+1)/2)*512 - 0.5 is not within 1e-9 of a .5, both agree.
  Rng rng(3);
  for (int i = 0; i < 100000; ++i) {
    const double t = rng.uniform() * 2.2 - 1.1;
    const double s = ((t + 1.0) / 2.0) * 512.0 - 0.5;
    const double frac = s - std::floor(s);
    if (std::abs(frac - 0.5) < 1e-9) continue;
    const int32_t expected = std::clamp(static_cast<int32_t>(std::floor(s + 0.5)), 0, 511);
    ASSERT_EQ(discretize(t), expected) << t;
  }
}

}  // namespace
}  // namespace mm
