#include "meshmosaic/pipeline/model_generator.h"

#include <omp.h>

#include "meshmosaic/model/loader.h"
#include "meshmosaic/model/patch_engine.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/pipeline/segment.h"

namespace mm {
namespace {

constexpr int kPointColumns = 6;  // x y z nx ny nz, as the pipeline packs them

class ModelGenerator final : public PatchGenerator {
 public:
  ModelGenerator(std::string path, LoadedModel loaded, int threads, DType kv_dtype)
      : path_(std::move(path)), loaded_(std::move(loaded)), threads_(threads), kv_dtype_(kv_dtype) {}

  Result<std::vector<std::vector<PatchResult>>> generate(std::span<const PatchRequest> requests,
                                                         int max_sequences) override {
    std::vector<PatchJob> jobs;
    jobs.reserve(requests.size());
    for (const PatchRequest& request : requests) jobs.push_back(request.job());
    auto output = generate_patches(loaded_.model, jobs, max_sequences, threads_, kv_dtype_);
    if (!output.ok()) return Status(output.status().code(), path_ + ": " + output.status().message());
    return output;
  }

  int points_per_cloud() const override { return model_config().encoder.n_points; }
  bool wants_global_points() const override { return model_config().extensions.global_condition; }
  bool global_points_in_patch_frame() const override { return model_config().extensions.global_frame == "patch"; }
  bool decode_swaps_xz() const override { return model_config().vocab.decode_swap_xz; }
  int max_boundary_faces() const override { return model_config().extensions.max_boundary_faces; }
  int patch_faces() const override { return patch_faces_for_window(model_config().decoder.window); }

  uint64_t sequence_bytes(int64_t max_tokens) const override {
    return mm::session_bytes(loaded_.model, kv_dtype_, max_tokens);
  }
  uint64_t condition_bytes() const override {
    return condition_kv_bytes(loaded_.model, model_config().context_tokens());
  }
  std::string description() const override { return model_description(path_, model_config()); }

 private:
  const ModelConfig& model_config() const { return loaded_.model.config(); }

  std::string path_;
  LoadedModel loaded_;
  int threads_;
  DType kv_dtype_;
};

}  // namespace

Result<LoadedModel> load_pipeline_model(const std::string& model_path, DType kv_dtype) {
  MM_ASSIGN_OR_RETURN(LoadedModel loaded, load_model(model_path));
  if (const Status kv = check_kv_dtype(loaded.model, kv_dtype); !kv.ok()) {
    return Status(kv.code(), model_path + ": " + kv.message());
  }
  const EncoderConfig& encoder = loaded.model.config().encoder;
  if (3 + encoder.point_feats != kPointColumns) {
    return model_error(model_path + ": encoder.point_feats is " + std::to_string(encoder.point_feats) +
                       "; the pipeline provides 3 (normals)");
  }
  return loaded;
}

std::string model_description(const std::string& model_path, const ModelConfig& config) {
  const ExtensionsConfig& x = config.extensions;
  std::string extensions;
  if (x.global_condition) extensions += " global";
  if (x.boundary_gru) extensions += " gru";
  if (x.boundary_prefix) extensions += " prefix";
  return "model " + model_path + " (" + std::to_string(parameter_count(config)) + " parameters, extensions:" +
         (extensions.empty() ? std::string(" none") : extensions) + ")";
}

GeneratorFactory model_generator_factory() {
  return [](const std::string& model_path, const EngineOptions& engine) -> Result<std::unique_ptr<PatchGenerator>> {
    MM_ASSIGN_OR_RETURN(LoadedModel loaded, load_pipeline_model(model_path, engine.kv_dtype));
    const int n_threads = engine.threads > 0 ? engine.threads : omp_get_max_threads();
    return std::unique_ptr<PatchGenerator>(new ModelGenerator(model_path, std::move(loaded), n_threads, engine.kv_dtype));
  };
}

}  // namespace mm
