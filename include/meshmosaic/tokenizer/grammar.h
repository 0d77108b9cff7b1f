// Which token ids may come next in a DeepMesh stream: the grammar of what the serializer emits
// (spec A.7), used by the sampler as an optional mask. It changes nothing by itself: with the
// mask off, sampling and decoding are unaffected.
//
// Accepted language (after the BOS prompt):
//   stream     := first_fan fan* EOS
//   first_fan  := P B O  neighbour{2,}          (the first neighbour may be compressed)
//   fan        := P* B O  P B O  neighbour{1,}  (first neighbour always in full: the quirk)
//   neighbour  := O | B O | P B O
// with these constraints, each of which the serializer never violates on a mesh from the A.5
// chain:
//   - a B directly after an O differs from the current block; a P directly after an O differs
//     from the current patch (the serializer only writes what changed). A P right after a later
//     fan's centre may repeat the centre's patch (it is always written).
//   - a neighbour vertex differs from the previous vertex and from the fan centre (paths step
//     between distinct vertices; preprocessing merged equal cells), so no triangle is degenerate.
//   - P* and EOS only once the current fan has at least 3 vertices (one triangle).
//   - BOS never; after EOS only EOS (padding).
// What it forbids is exactly what the decoder would ignore (BOS, stray P*, EOS too early), drop
// (fans of < 3 vertices), place outside the grid (an offset before a block token in a fan) or
// turn into a degenerate or unsupported triangle. Every stream it accepts decodes with no
// ignored token, no dropped fan and all vertices inside [0, 511].
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/tokenizer/vocab.h"

namespace mm {

struct TokenRange {
  Token begin;  // first allowed id
  Token end;    // one past the last
};

// Bit (1 << TokenType) set when some id of that type may come next.
using TokenTypeMask = uint32_t;
constexpr TokenTypeMask type_bit(vocab::TokenType t) { return 1u << static_cast<unsigned>(t); }

class TokenGrammar {
 public:
  enum class State : uint8_t {
    fan_centre,      // expect the first fan's centre patch P
    centre_block,    // after the centre's P or P*: expect B
    centre_offset,   // after the centre's B: expect O
    neighbour_full,  // after a later fan's centre: the first neighbour's P
    vertex_block,    // after a neighbour's P: expect B
    vertex_offset,   // after a neighbour's B: expect O
    after_vertex,    // after a vertex: O | B | P | P* | EOS
    done,            // after EOS
  };

  // The state right after the BOS prompt.
  TokenGrammar() = default;

  // Replays `tokens` (a leading BOS is skipped). Error (bad_input) naming the first token the
  // grammar does not allow.
  static Result<TokenGrammar> from_prefix(std::span<const Token> tokens);

  State state() const { return state_; }
  // Vertices of the current fan so far (centre included).
  int32_t fan_vertices() const { return fan_vertices_; }

  bool allows(Token t) const;
  TokenTypeMask allowed_types() const;
  // The allowed ids as at most 6 disjoint ascending ranges; `out` is cleared first.
  void allowed_ranges(std::vector<TokenRange>& out) const;
  // logits[t] = -inf for every id t in [0, logits.size()) not allowed.
  void apply_mask(std::span<float> logits) const;

  // Advances by one token; returns false (state unchanged) if the token is not allowed.
  bool accept(Token t);

 private:
  State state_ = State::fan_centre;
  bool first_fan_ = true;
  int32_t fan_vertices_ = 0;
  Token cur_patch_ = -1, cur_block_ = -1;      // patch and block of the last vertex
  Token prev_offset_ = -1;                     // offset of the last vertex
  Token centre_patch_ = -1, centre_block_ = -1, centre_offset_ = -1;
  Token pend_patch_ = -1, pend_block_ = -1;    // the vertex being spelled
};

}  // namespace mm
