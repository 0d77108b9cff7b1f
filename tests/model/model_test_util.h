// Configs shared by the model tests.
#pragma once

#include <gtest/gtest.h>

#include "meshmosaic/arch/config.h"

namespace mm::testing_util {

// `c` as the ValidConfig that bind_weights and Model::create take; a test failure (and the tiny
// preset instead) when it is not valid.
inline ValidConfig valid(const ModelConfig& c) {
  auto v = ValidConfig::make(c);
  if (!v.ok()) {
    ADD_FAILURE() << v.status().message();
    v = ValidConfig::make(*preset_config("tiny"));
  }
  return *v;
}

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
