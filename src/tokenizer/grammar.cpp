#include "meshmosaic/tokenizer/grammar.h"

#include <algorithm>
#include <limits>
#include <string>
#include <utility>

namespace mm {

using vocab::TokenType;

namespace {
constexpr int32_t min_fan_vertices = 3;  // one triangle
}

bool TokenGrammar::allows(Token t) const {
  const TokenType type = vocab::token_type(t);
  // A vertex (p, b, o) may not repeat the previous vertex or the fan centre.
  auto new_vertex = [&](Token p, Token b, Token o) {
    return !(p == cur_patch_ && b == cur_block_ && o == prev_offset_) &&
           !(p == centre_patch_ && b == centre_block_ && o == centre_offset_);
  };
  switch (state_) {
    case State::fan_centre:
    case State::neighbour_full: return type == TokenType::patch;
    case State::centre_block:
    case State::vertex_block: return type == TokenType::block;
    case State::centre_offset: return type == TokenType::offset;
    case State::vertex_offset:
      return type == TokenType::offset && new_vertex(pend_patch_, pend_block_, t);
    case State::after_vertex:
      switch (type) {
        case TokenType::offset: return new_vertex(cur_patch_, cur_block_, t);
        case TokenType::block: return t != cur_block_;
        case TokenType::patch: return t != cur_patch_;
        case TokenType::fan_patch:
        case TokenType::eos: return fan_vertices_ >= min_fan_vertices;
        default: return false;
      }
    case State::done: return type == TokenType::eos;
  }
  return false;
}

TokenTypeMask TokenGrammar::allowed_types() const {
  switch (state_) {
    case State::fan_centre:
    case State::neighbour_full: return type_bit(TokenType::patch);
    case State::centre_block:
    case State::vertex_block: return type_bit(TokenType::block);
    case State::centre_offset:
    case State::vertex_offset: return type_bit(TokenType::offset);
    case State::after_vertex: {
      TokenTypeMask m = type_bit(TokenType::offset) | type_bit(TokenType::block) |
                        type_bit(TokenType::patch);
      if (fan_vertices_ >= min_fan_vertices) {
        m |= type_bit(TokenType::fan_patch) | type_bit(TokenType::eos);
      }
      return m;
    }
    case State::done: return type_bit(TokenType::eos);
  }
  return 0;
}

void TokenGrammar::allowed_ranges(std::vector<TokenRange>& out) const {
  out.clear();
  auto add = [&](Token b, Token e) {
    if (b >= e) return;
    if (!out.empty() && out.back().end == b) {
      out.back().end = e;
    } else {
      out.push_back({b, e});
    }
  };
  // [b, e) without the ids in `holes` (ascending, may hold ids outside the range or repeats).
  auto add_except = [&](Token b, Token e, Token h0, Token h1) {
    if (h0 > h1) std::swap(h0, h1);
    Token at = b;
    for (Token h : {h0, h1}) {
      if (h < at || h >= e) continue;
      add(at, h);
      at = h + 1;
    }
    add(at, e);
  };
  constexpr Token none = -1;
  // Offsets that would repeat the previous vertex or the centre, given the vertex's (p, b).
  auto offset_holes = [&](Token p, Token b, Token& h0, Token& h1) {
    h0 = (p == cur_patch_ && b == cur_block_) ? prev_offset_ : none;
    h1 = (p == centre_patch_ && b == centre_block_) ? centre_offset_ : none;
  };
  Token h0 = none, h1 = none;
  switch (state_) {
    case State::fan_centre:
    case State::neighbour_full: add(vocab::patch_begin, vocab::patch_end); break;
    case State::centre_block:
    case State::vertex_block: add(vocab::block_begin, vocab::block_end); break;
    case State::centre_offset: add(vocab::offset_begin, vocab::offset_end); break;
    case State::vertex_offset:
      offset_holes(pend_patch_, pend_block_, h0, h1);
      add_except(vocab::offset_begin, vocab::offset_end, h0, h1);
      break;
    case State::after_vertex:
      add_except(vocab::patch_begin, vocab::patch_end, cur_patch_, none);
      add_except(vocab::block_begin, vocab::block_end, cur_block_, none);
      offset_holes(cur_patch_, cur_block_, h0, h1);
      add_except(vocab::offset_begin, vocab::offset_end, h0, h1);
      if (fan_vertices_ >= min_fan_vertices) {
        add(vocab::fan_patch_begin, vocab::fan_patch_end);
        add(vocab::eos, vocab::eos + 1);
      }
      break;
    case State::done: add(vocab::eos, vocab::eos + 1); break;
  }
}

void TokenGrammar::apply_mask(std::span<float> logits) const {
  std::vector<TokenRange> ranges;
  allowed_ranges(ranges);
  const auto n = static_cast<Token>(logits.size());
  Token at = 0;
  constexpr float neg_inf = -std::numeric_limits<float>::infinity();
  for (const TokenRange& r : ranges) {
    for (Token t = at; t < std::min(r.begin, n); ++t) logits[t] = neg_inf;
    at = std::max(at, r.end);
  }
  for (Token t = at; t < n; ++t) logits[t] = neg_inf;
}

bool TokenGrammar::accept(Token t) {
  if (!allows(t)) return false;
  switch (state_) {
    case State::fan_centre:
      pend_patch_ = t;
      state_ = State::centre_block;
      break;
    case State::centre_block:
      pend_block_ = t;
      state_ = State::centre_offset;
      break;
    case State::centre_offset:
      centre_patch_ = cur_patch_ = pend_patch_;
      centre_block_ = cur_block_ = pend_block_;
      centre_offset_ = prev_offset_ = t;
      fan_vertices_ = 1;
      state_ = first_fan_ ? State::after_vertex : State::neighbour_full;
      break;
    case State::neighbour_full:
      pend_patch_ = t;
      state_ = State::vertex_block;
      break;
    case State::vertex_block:
      pend_block_ = t;
      state_ = State::vertex_offset;
      break;
    case State::vertex_offset:
      cur_patch_ = pend_patch_;
      cur_block_ = pend_block_;
      prev_offset_ = t;
      ++fan_vertices_;
      state_ = State::after_vertex;
      break;
    case State::after_vertex:
      switch (vocab::token_type(t)) {
        case TokenType::offset:
          prev_offset_ = t;
          ++fan_vertices_;
          break;
        case TokenType::block:
          pend_patch_ = cur_patch_;
          pend_block_ = t;
          state_ = State::vertex_offset;
          break;
        case TokenType::patch:
          pend_patch_ = t;
          state_ = State::vertex_block;
          break;
        case TokenType::fan_patch:
          first_fan_ = false;
          fan_vertices_ = 0;
          pend_patch_ = t - vocab::fan_patch_begin;
          state_ = State::centre_block;
          break;
        default:  // EOS
          state_ = State::done;
          break;
      }
      break;
    case State::done: break;
  }
  return true;
}

Result<TokenGrammar> TokenGrammar::from_prefix(std::span<const Token> tokens) {
  TokenGrammar g;
  size_t i = (!tokens.empty() && tokens[0] == vocab::bos) ? 1 : 0;
  for (; i < tokens.size(); ++i) {
    if (!g.accept(tokens[i])) {
      return input_error("token " + std::to_string(i) + " (" + std::to_string(tokens[i]) + ", " +
                         vocab::token_type_name(vocab::token_type(tokens[i])) +
                         ") is not allowed by the token grammar here");
    }
  }
  return g;
}

}  // namespace mm
