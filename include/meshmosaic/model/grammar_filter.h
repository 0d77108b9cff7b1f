// The tokenizer's grammar (tokenizer/grammar.h) as a generate() TokenFilter: before every draw,
// only the ids that TokenGrammar allows next stay allowed. Off (no filter) reproduces DeepMesh.
#pragma once

#include <cstdint>

#include "meshmosaic/model/sampler.h"

namespace mm {

// The grammar starts after the first `prompt_tokens` tokens of the sequence (the prompt, BOS
// included: [BOS] → 1; MeshMosaic's boundary prefix + BOS → its length). The filter keeps its own
// grammar state and advances it by the tokens appended since its last call, so it must be used
// for one generation only (make a new one per generate() call). Needs the DeepMesh vocabulary.
TokenFilter make_grammar_filter(int64_t prompt_tokens);

}  // namespace mm
