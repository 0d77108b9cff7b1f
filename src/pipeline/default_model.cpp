#include "meshmosaic/pipeline/default_model.h"

#include <cstdlib>
#include <filesystem>
#include <vector>

#include <nlohmann/json.hpp>

#include "meshmosaic/weights/weights.h"

namespace mm {
namespace {

// Where the demo model is looked for, in order.
std::vector<std::string> demo_model_candidates() {
  std::vector<std::string> out;
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) out.push_back((exe.parent_path().parent_path() / "share" / "meshmosaic" / "demo.mmw").string());
  out.push_back(std::string(MESHMOSAIC_SOURCE_DIR) + "/models/demo.mmw");
  return out;
}

std::string demo_model_notice(const std::string& path) {
  std::string trained_on = "a few example meshes";
  if (auto weights = Weights::open(path); weights.ok()) {
    const auto provenance = nlohmann::json::parse(weights->provenance_json(), nullptr, false);
    if (provenance.is_object() && provenance.contains("shapes") && provenance["shapes"].is_array() &&
        !provenance["shapes"].empty()) {
      std::string names;
      for (const auto& s : provenance["shapes"]) names += (names.empty() ? "" : ", ") + (s.is_string() ? s.get<std::string>() : s.dump());
      trained_on = std::to_string(provenance["shapes"].size()) + " example meshes (" + names + ")";
    }
  }
  return "using the built-in demo model " + path + ", a small network trained on " + trained_on +
         " to show the method, not a production model (greedy decoding unless --temperature is given); for "
         "real weights pass --model FILE.mmw "
         "(weights-format/convert_deepmesh.py converts DeepMesh checkpoints) or set MESHMOSAIC_MODEL";
}

}  // namespace

std::optional<DefaultModel> find_default_model() {
  if (const char* env = std::getenv("MESHMOSAIC_MODEL"); env != nullptr && *env != '\0') return DefaultModel{env, "", {}};
  for (const std::string& path : demo_model_candidates()) {
    std::error_code ec;
    if (std::filesystem::is_regular_file(path, ec)) return DefaultModel{path, demo_model_notice(path), 0.0f};
  }
  return std::nullopt;
}

}  // namespace mm
