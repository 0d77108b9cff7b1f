// The token grammar: it accepts what the serializer writes, forbids what the decoder would waste,
// and its three views (allows, allowed_ranges, apply_mask) agree.
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/tokenizer/tokenizer.h"

namespace mm {
namespace {

using vocab::TokenType;

// allows() and allowed_ranges() and apply_mask() describe the same set, and allowed_types()
// names exactly the types present.
void expect_views_agree(const TokenGrammar& g) {
  std::vector<TokenRange> ranges;
  g.allowed_ranges(ranges);
  ASSERT_LE(ranges.size(), 6u);
  for (size_t i = 1; i < ranges.size(); ++i) ASSERT_LT(ranges[i - 1].end, ranges[i].begin);
  std::vector<float> logits(vocab::vocab_size, 1.0f);
  g.apply_mask(logits);
  TokenTypeMask types = 0;
  size_t r = 0;
  for (Token t = -3; t < vocab::vocab_size + 3; ++t) {
    while (r < ranges.size() && ranges[r].end <= t) ++r;
    const bool in_range = r < ranges.size() && ranges[r].begin <= t;
    ASSERT_EQ(g.allows(t), in_range) << "token " << t;
    if (t >= 0 && t < vocab::vocab_size) {
      ASSERT_EQ(std::isinf(logits[t]), !in_range) << "token " << t;
    }
    if (in_range) types |= type_bit(vocab::token_type(t));
  }
  EXPECT_EQ(types, g.allowed_types());
}

TEST(Grammar, AcceptsTheGoldenTetrahedronAndForbidsAfterEos) {
  const std::vector<Token> tokens = {0,  64,  3852, 3,    71, 3843, 12, 120, 3708, 48, 512, 1548,
                                     3,  71,  3843, 4675, 71, 3843, 48, 512, 1548, 12, 120, 3708};
  TokenGrammar g;
  for (Token t : tokens) {
    expect_views_agree(g);
    ASSERT_TRUE(g.accept(t)) << t;
  }
  ASSERT_TRUE(g.accept(vocab::eos));
  EXPECT_EQ(g.state(), TokenGrammar::State::done);
  EXPECT_FALSE(g.allows(0));
  EXPECT_TRUE(g.allows(vocab::eos));  // padding
  expect_views_agree(g);
}

TEST(Grammar, StateByState) {
  TokenGrammar g;
  // Start: only a plain patch (the first fan's centre).
  EXPECT_EQ(g.allowed_types(), type_bit(TokenType::patch));
  EXPECT_FALSE(g.allows(vocab::bos));
  EXPECT_FALSE(g.allows(vocab::eos));
  EXPECT_FALSE(g.allows(4672));
  EXPECT_FALSE(g.allows(600));
  ASSERT_TRUE(g.accept(42));
  EXPECT_EQ(g.allowed_types(), type_bit(TokenType::block));
  ASSERT_TRUE(g.accept(64));
  EXPECT_EQ(g.allowed_types(), type_bit(TokenType::offset));
  ASSERT_TRUE(g.accept(576));
  EXPECT_EQ(g.fan_vertices(), 1);
  // First fan, after the centre: compressed neighbour allowed, but not the centre again, not the
  // current block or patch again, no P*/EOS yet.
  EXPECT_FALSE(g.allows(576));
  EXPECT_TRUE(g.allows(577));
  EXPECT_FALSE(g.allows(64));
  EXPECT_TRUE(g.allows(65));
  EXPECT_FALSE(g.allows(42));
  EXPECT_TRUE(g.allows(41));
  EXPECT_FALSE(g.allows(4700));
  EXPECT_FALSE(g.allows(vocab::eos));
  ASSERT_TRUE(g.accept(1600));
  EXPECT_FALSE(g.allows(1600));  // same vertex twice
  EXPECT_FALSE(g.allows(576));   // the centre
  EXPECT_FALSE(g.allows(vocab::eos));
  ASSERT_TRUE(g.accept(1664));
  EXPECT_EQ(g.fan_vertices(), 3);
  EXPECT_TRUE(g.allows(vocab::eos));
  EXPECT_TRUE(g.allows(4714));
  ASSERT_TRUE(g.accept(4714));
  // A later fan: P* then B, O; the first neighbour must be written in full (P first), and may
  // repeat the centre's patch.
  EXPECT_EQ(g.allowed_types(), type_bit(TokenType::block));
  ASSERT_TRUE(g.accept(64));
  ASSERT_TRUE(g.accept(576));
  EXPECT_EQ(g.allowed_types(), type_bit(TokenType::patch));
  EXPECT_TRUE(g.allows(42));
  ASSERT_TRUE(g.accept(42));
  ASSERT_TRUE(g.accept(64));
  EXPECT_FALSE(g.allows(576));  // would be the centre
  ASSERT_TRUE(g.accept(3000));
  EXPECT_FALSE(g.allows(vocab::eos));  // two vertices: no face yet
  ASSERT_TRUE(g.accept(3001));
  EXPECT_TRUE(g.allows(vocab::eos));
}

TEST(Grammar, FromPrefixReportsTheFirstBadToken) {
  auto ok = TokenGrammar::from_prefix(std::vector<Token>{vocab::bos, 0, 64, 3852});
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->fan_vertices(), 1);
  auto bad = TokenGrammar::from_prefix(std::vector<Token>{vocab::bos, 0, 64, 3852, vocab::bos});
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), ErrorCode::bad_input);
  EXPECT_NE(bad.status().message().find("token 4 (4736, BOS)"), std::string::npos) << bad.status().message();
  EXPECT_FALSE(TokenGrammar::from_prefix(std::vector<Token>{64}).ok());          // block first
  EXPECT_FALSE(TokenGrammar::from_prefix(std::vector<Token>{4672}).ok());        // P* first
  EXPECT_FALSE(TokenGrammar::from_prefix(std::vector<Token>{0, 600}).ok());      // offset before block
  EXPECT_FALSE(TokenGrammar::from_prefix(std::vector<Token>{0, 64, 600, 4672}).ok());  // fan of one
  EXPECT_FALSE(TokenGrammar::from_prefix(std::vector<Token>{0, 64, 600, 601, 602, 4672, 600}).ok());
  EXPECT_FALSE(TokenGrammar::from_prefix(std::vector<Token>{0, 64, 600, 601, 602, -1}).ok());
  EXPECT_FALSE(TokenGrammar::from_prefix(std::vector<Token>{0, 64, 600, 601, 602, 4738}).ok());
}

TEST(Grammar, RejectingLeavesTheStateUnchanged) {
  TokenGrammar g;
  ASSERT_TRUE(g.accept(0));
  EXPECT_FALSE(g.accept(600));
  EXPECT_EQ(g.state(), TokenGrammar::State::centre_block);
  EXPECT_TRUE(g.accept(64));
}

// Sampling uniformly among the allowed ids (with a growing pull towards EOS) always yields a
// stream the decoder uses completely: no ignored token, no dropped fan, every vertex inside the
// grid, no degenerate triangle, every face from a complete fan.
TEST(Grammar, MaskedRandomStreamsDecodeCleanly) {
  Rng rng(2024);
  std::vector<TokenRange> ranges;
  for (int iter = 0; iter < 300; ++iter) {
    SCOPED_TRACE(iter);
    TokenGrammar g;
    std::vector<Token> stream = {vocab::bos};
    // Random local patch/block region, so that compressed forms and the repeat rules are hit.
    const int32_t spread = rng.below(2) ? 2 : 64;
    while (g.state() != TokenGrammar::State::done && stream.size() < 400) {
      if (iter % 10 == 0) expect_views_agree(g);
      if (g.allows(vocab::eos) && rng.below(200) < stream.size() / 4) {
        ASSERT_TRUE(g.accept(vocab::eos));
        stream.push_back(vocab::eos);
        break;
      }
      g.allowed_ranges(ranges);
      // Pick a range by type weight, then an id inside it near its start.
      const TokenRange r = ranges[rng.below(ranges.size())];
      const Token t = r.begin + static_cast<Token>(rng.below(static_cast<uint64_t>(std::min(spread, r.end - r.begin))));
      ASSERT_TRUE(g.allows(t));
      ASSERT_TRUE(g.accept(t));
      stream.push_back(t);
    }
    const Detokenized d = decode_stream(stream);
    EXPECT_EQ(d.stats.ignored_tokens, 0u);
    EXPECT_EQ(d.stats.dropped_segments, 0u);
    EXPECT_EQ(d.stats.outside_vertices, 0u);
    const bool terminated = stream.back() == vocab::eos;
    for (size_t f = 0; f < d.n_faces(); ++f) {
      const GridCoord &a = d.corners[3 * f], &b = d.corners[3 * f + 1], &c = d.corners[3 * f + 2];
      EXPECT_TRUE(a != b && b != c && a != c) << "face " << f;
      if (terminated) {
        EXPECT_TRUE(d.face_complete[f]);
      }
    }
  }
}

}  // namespace
}  // namespace mm
