#include "meshmosaic/model/grammar_filter.h"

#include <algorithm>
#include <memory>
#include <vector>

#include "meshmosaic/tokenizer/grammar.h"

namespace mm {

TokenFilter make_grammar_filter(int64_t prompt_tokens) {
  struct State {
    TokenGrammar grammar;
    size_t consumed = 0;
    std::vector<TokenRange> ranges;
  };
  auto state = std::make_shared<State>();
  state->consumed = static_cast<size_t>(std::max<int64_t>(prompt_tokens, 0));
  return [state](std::span<const int32_t> sequence, std::span<uint8_t> allowed) {
    State& s = *state;
    for (; s.consumed < sequence.size(); ++s.consumed) {
      // A token the mask forbade cannot have been drawn; if the caller injected one anyway the
      // grammar keeps its state and keeps constraining what follows.
      s.grammar.accept(sequence[s.consumed]);
    }
    s.grammar.allowed_ranges(s.ranges);
    size_t next = 0;  // clear everything outside the (ascending, disjoint) allowed ranges
    for (const TokenRange& r : s.ranges) {
      const size_t b = std::min(static_cast<size_t>(r.begin), allowed.size());
      std::fill(allowed.begin() + static_cast<std::ptrdiff_t>(next), allowed.begin() + static_cast<std::ptrdiff_t>(b), 0);
      next = std::min(static_cast<size_t>(r.end), allowed.size());
    }
    std::fill(allowed.begin() + static_cast<std::ptrdiff_t>(next), allowed.end(), 0);
  };
}

}  // namespace mm
