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
  if (t->f32() == nullptr) {
    return model_error(weights_.path() + ": tensor '" + name + "' is " + dtype_name(t->dtype) +
                       "; this engine runs f32 weights only (convert with --dtype f32)");
  }
  return t->f32();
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
