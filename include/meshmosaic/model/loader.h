// Opens a .mmw file for the engine: the validated mapping (weights module) and a Model whose
// weight views point straight into it (no copy) for f32 tensors. The engine computes in f32, so
// f16, bf16 and q8_0 tensors are widened once at load into buffers the LoadedModel owns (memory
// then grows by the f32 size of those tensors; small models such as the demo ship as f16).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/model/model.h"
#include "meshmosaic/model/model_weights.h"
#include "meshmosaic/weights/weights.h"

namespace mm {

using WidenedTensors = std::vector<std::unique_ptr<float[]>>;

// TensorSource over an open .mmw file: f32 tensors straight from the mapping, others widened into
// `widened` (which must outlive the model bound from this source).
class MmwTensorSource : public TensorSource {
 public:
  MmwTensorSource(const Weights& weights, WidenedTensors& widened) : weights_(weights), widened_(widened) {}
  Result<const float*> f32(const std::string& name, const std::vector<int64_t>& shape) const override;
  size_t size() const override { return weights_.tensors().size(); }

 private:
  const Weights& weights_;
  WidenedTensors& widened_;
};

struct LoadedModel {
  Weights file;            // keeps the mapping alive; Model points into it
  WidenedTensors widened;  // f32 copies of the tensors stored in another dtype
  Model model;
};

// Weights::open + bind_weights + Model::create; errors name the file.
Result<LoadedModel> load_model(const std::string& path);

}  // namespace mm
