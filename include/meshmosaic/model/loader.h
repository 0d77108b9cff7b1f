// Opens a .mmw file for the engine: the validated mapping (weights module) and a Model whose
// weight views point straight into it, in the dtype each tensor is stored in. Nothing is copied
// or widened: the resident memory of a model is about its file size.
#pragma once

#include <string>

#include "meshmosaic/core/status.h"
#include "meshmosaic/model/model.h"
#include "meshmosaic/arch/tensors.h"
#include "meshmosaic/weights/weights.h"

namespace mm {

// TensorSource over an open .mmw file. Matrices are checked once more for what the kernels rely
// on: q8_0 scales finite (a NaN or infinite scale is a model error naming the tensor and block).
class MmwTensorSource : public TensorSource {
 public:
  explicit MmwTensorSource(const Weights& weights) : weights_(weights) {}
  Result<kernels::Matrix> matrix(const std::string& name, int64_t rows, int64_t cols) const override;
  Result<const float*> vector(const std::string& name, int64_t n) const override;
  size_t size() const override { return weights_.tensors().size(); }

 private:
  Result<const TensorView*> find(const std::string& name, const std::vector<int64_t>& shape) const;
  const Weights& weights_;
};

struct LoadedModel {
  Weights file;  // keeps the mapping alive; Model points into it
  Model model;
};

// Weights::open + bind_weights + Model::create; errors name the file.
Result<LoadedModel> load_model(const std::string& path);

}  // namespace mm
