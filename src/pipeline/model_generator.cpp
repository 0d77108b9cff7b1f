#include "meshmosaic/pipeline/model_generator.h"

namespace mm {

GeneratorFactory model_generator_factory() {
  return [](const std::string& model_path, int) -> Result<std::unique_ptr<PatchGenerator>> {
    return model_error(model_path + ": the inference engine is not part of this build yet");
  };
}

}  // namespace mm
