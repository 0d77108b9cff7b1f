// Configs shared by the model tests.
#pragma once

#include "meshmosaic/arch/config.h"

namespace mm::testing_util {

// The tiny preset with every width a multiple of 32, so that q8_0 applies to all its matrices.
inline ModelConfig blocked_tiny_config() {
  ModelConfig c = *preset_config("tiny");
  c.decoder.n_embd = 32;
  c.decoder.head_size = 16;
  c.decoder.intermediate_size = 64;
  c.encoder.width = 32;
  c.encoder.cond_dim = 32;
  return c;
}

}  // namespace mm::testing_util
