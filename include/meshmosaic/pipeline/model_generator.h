// The network behind the pipeline: a PatchGenerator that runs a .mmw model with the engine.
#pragma once

#include "meshmosaic/pipeline/run.h"

namespace mm {

// The factory run_meshmosaic uses for --model.
GeneratorFactory model_generator_factory();

}  // namespace mm
