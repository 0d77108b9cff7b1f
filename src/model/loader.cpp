#include "meshmosaic/model/loader.h"

namespace mm {

Result<const float*> MmwTensorSource::f32(const std::string& name, const std::vector<int64_t>& shape) const {
  const TensorView* t = weights_.find(name);
  if (t == nullptr) return model_error(weights_.path() + ": tensor '" + name + "' is missing");
  if (!std::equal(t->shape.begin(), t->shape.end(), shape.begin(), shape.end())) {
    std::string want = "[";
    for (size_t i = 0; i < shape.size(); ++i) want += (i ? ", " : "") + std::to_string(shape[i]);
    return model_error(weights_.path() + ": tensor '" + name + "' has shape " + t->shape_string() + ", expected " +
                       want + "]");
  }
  if (const float* data = t->f32()) return data;
  auto& copy = widened_.emplace_back(std::make_unique<float[]>(static_cast<size_t>(t->numel())));
  dtype_to_f32(t->dtype, t->data, t->numel(), copy.get());
  return copy.get();
}

Result<LoadedModel> load_model(const std::string& path) {
  MM_ASSIGN_OR_RETURN(Weights file, Weights::open(path));
  WidenedTensors widened;
  const MmwTensorSource source(file, widened);
  auto weights = bind_weights(file.config(), source);
  if (!weights.ok()) {
    const std::string& msg = weights.status().message();
    // Messages from the source already name the file.
    return Status(weights.status().code(), msg.rfind(path, 0) == 0 ? msg : path + ": " + msg);
  }
  auto model = Model::create(file.config(), std::move(*weights));
  if (!model.ok()) return Status(model.status().code(), path + ": " + model.status().message());
  return LoadedModel{std::move(file), std::move(widened), std::move(*model)};
}

}  // namespace mm
