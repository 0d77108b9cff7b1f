#include "meshmosaic/model/loader.h"

#include <cmath>
#include <cstring>

namespace mm {

Result<const TensorView*> MmwTensorSource::find(const std::string& name, const std::vector<int64_t>& shape) const {
  const TensorView* t = weights_.find(name);
  if (t == nullptr) return model_error(weights_.path() + ": tensor '" + name + "' is missing");
  if (!std::equal(t->shape.begin(), t->shape.end(), shape.begin(), shape.end())) {
    std::string want = "[";
    for (size_t i = 0; i < shape.size(); ++i) want += (i ? ", " : "") + std::to_string(shape[i]);
    return model_error(weights_.path() + ": tensor '" + name + "' has shape " + t->shape_string() + ", expected " +
                       want + "]");
  }
  return t;
}

Result<kernels::Matrix> MmwTensorSource::matrix(const std::string& name, int64_t rows, int64_t cols) const {
  MM_ASSIGN_OR_RETURN(const TensorView* t, find(name, {rows, cols}));
  if (t->dtype == DType::q8_0) {
    const auto* bytes = static_cast<const unsigned char*>(t->data);
    for (int64_t b = 0; b < t->numel() / kQ8Block; ++b) {
      uint16_t d;
      std::memcpy(&d, bytes + b * kQ8BlockBytes, sizeof(d));
      if (!std::isfinite(f16_to_f32(d))) {
        return model_error(weights_.path() + ": tensor '" + name + "': q8_0 block " + std::to_string(b) +
                           " has a non-finite scale");
      }
    }
  }
  return kernels::Matrix{t->dtype, t->data, rows, cols, cols};
}

Result<const float*> MmwTensorSource::vector(const std::string& name, int64_t n) const {
  MM_ASSIGN_OR_RETURN(const TensorView* t, find(name, {n}));
  if (const float* data = t->f32()) return data;
  return model_error(weights_.path() + ": tensor '" + name + "': dtype " + dtype_name(t->dtype) +
                     ", but 1-D tensors are always f32");
}

Result<LoadedModel> load_model(const std::string& path) {
  MM_ASSIGN_OR_RETURN(Weights file, Weights::open(path));
  const MmwTensorSource source(file);
  auto weights = bind_weights(file.config(), source);
  if (!weights.ok()) {
    const std::string& msg = weights.status().message();
    // Messages from the source already name the file.
    return Status(weights.status().code(), msg.rfind(path, 0) == 0 ? msg : path + ": " + msg);
  }
  auto model = Model::create(file.config(), std::move(*weights));
  if (!model.ok()) return Status(model.status().code(), path + ": " + model.status().message());
  return LoadedModel{std::move(file), std::move(*model)};
}

}  // namespace mm
