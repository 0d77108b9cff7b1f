#include "meshmosaic/tokenizer/vocab.h"

namespace mm::vocab {

const char* token_type_name(TokenType type) {
  switch (type) {
    case TokenType::patch: return "patch";
    case TokenType::block: return "block";
    case TokenType::offset: return "offset";
    case TokenType::fan_patch: return "fan patch";
    case TokenType::bos: return "BOS";
    case TokenType::eos: return "EOS";
    case TokenType::invalid: return "out of range";
  }
  return "out of range";
}

}  // namespace mm::vocab
