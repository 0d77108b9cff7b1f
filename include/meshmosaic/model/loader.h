// Opens a .mmw file for the engine: the validated mapping (weights module) and a Model whose
// weight views point straight into it (no copy).
#pragma once

#include <string>

#include "meshmosaic/core/status.h"
#include "meshmosaic/model/model.h"
#include "meshmosaic/model/model_weights.h"
#include "meshmosaic/weights/weights.h"

namespace mm {

// TensorSource over an open .mmw file. Only f32 tensors are accepted for now.
class MmwTensorSource : public TensorSource {
 public:
  explicit MmwTensorSource(const Weights& weights) : weights_(weights) {}
  Result<const float*> f32(const std::string& name, const std::vector<int64_t>& shape) const override;
  size_t size() const override { return weights_.tensors().size(); }

 private:
  const Weights& weights_;
};

struct LoadedModel {
  Weights file;  // keeps the mapping alive; Model points into it
  Model model;
};

// Weights::open + bind_weights + Model::create; errors name the file.
Result<LoadedModel> load_model(const std::string& path);

}  // namespace mm
