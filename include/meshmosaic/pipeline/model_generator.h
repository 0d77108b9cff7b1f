// The network behind the pipeline: a PatchGenerator that runs a .mmw model with the engine.
#pragma once

#include <string>

#include "meshmosaic/model/loader.h"
#include "meshmosaic/model/patch_engine.h"
#include "meshmosaic/pipeline/run.h"

namespace mm {

// The factory run_meshmosaic uses for --model.
GeneratorFactory model_generator_factory();

// A model file as the pipeline uses it: load_model, then the checks of what the pipeline
// provides (point clouds with normals) and of the KV cache dtype (check_kv_dtype), before any
// other work. Errors name the file.
Result<LoadedModel> load_pipeline_model(const std::string& model_path, DType kv_dtype);

// "model PATH (N parameters, extensions: …)": the generator description of a model run.
std::string model_description(const std::string& model_path, const ModelConfig& config);

}  // namespace mm
