// ModelConfig: presets, validation, ValidConfig, JSON errors and the expected tensor list
// (config_json_test.cpp: the JSON text and every key).
#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <type_traits>

#include "meshmosaic/arch/config.h"
#include "meshmosaic/arch/tensors.h"

namespace mm {
namespace {

using json = nlohmann::json;

ModelConfig preset(const std::string& name) {
  auto c = preset_config(name);
  EXPECT_TRUE(c.ok()) << c.status().message();
  return c.ok() ? *c : ModelConfig{};
}

TEST(ConfigPresets, AllValid) {
  for (const std::string& name : preset_names()) {
    const ModelConfig c = preset(name);
    const Status s = validate_config(c);
    EXPECT_TRUE(s.ok()) << name << ": " << s.message();
  }
}

TEST(ConfigPresets, UnknownPresetIsUsageError) {
  auto c = preset_config("huge");
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), ErrorCode::usage);
  EXPECT_NE(c.status().message().find("huge"), std::string::npos);
}

TEST(ConfigPresets, DeepMeshShapes) {
  const ModelConfig c = preset("deepmesh-0.5b");
  EXPECT_EQ(c.decoder.n_embd, 1280);
  EXPECT_EQ(c.decoder.n_head, 10);
  EXPECT_EQ(c.decoder.head_size, 128);
  EXPECT_EQ(c.decoder.intermediate_size, 5120);
  EXPECT_EQ(c.decoder.vocab_size, 4738);
  EXPECT_EQ(c.n_blocks(), 21);
  EXPECT_EQ(c.decoder.window, 9000);
  EXPECT_EQ(c.decoder.slide, 4500);
  EXPECT_EQ(c.encoder.input_features(), 54);
  EXPECT_EQ(c.context_tokens(), 257);
  // Used-at-inference parameters of DeepMesh 0.5B (deepmesh-model.md §11: 908 149 121 in the
  // checkpoint minus the 121 236 609 unused Michelangelo parameters).
  EXPECT_EQ(parameter_count(c), 908149121LL - 121236609LL);
  EXPECT_EQ(expected_tensors(c).size(), 558u - 201u);  // 201 unused: 16 x 11 decoder blocks, 20 geo_decoder, 4 KL, shape_projection
}

TEST(ConfigPresets, TinyIsSmall) {
  const ModelConfig c = preset("tiny");
  EXPECT_EQ(c.decoder.vocab_size, 4738);
  EXPECT_LT(parameter_count(c) * 4, 1000000);  // f32 file well under 1 MB
  EXPECT_EQ(c.decoder.window, 90);
  EXPECT_EQ(c.decoder.slide, 45);
  const ModelConfig s = preset("small");
  EXPECT_GT(parameter_count(s), 2000000);
  EXPECT_LT(parameter_count(s), 10000000);
}

// The key set of DeepMesh's checkpoint (tests/data/deepmesh-state-dict-keys.txt: name and shape per line).
std::map<std::string, std::vector<int64_t>> deepmesh_keys() {
  std::map<std::string, std::vector<int64_t>> keys;
  std::ifstream in(std::string(MESHMOSAIC_SOURCE_DIR) + "/tests/data/deepmesh-state-dict-keys.txt");
  std::string line;
  while (std::getline(in, line)) {
    const size_t space = line.find(' ');
    if (space == std::string::npos) continue;
    std::vector<int64_t> shape;
    std::string dims = line.substr(space + 1);
    for (char& ch : dims) {
      if (ch == '[' || ch == ']' || ch == ',') ch = ' ';
    }
    std::istringstream ds(dims);
    int64_t v;
    while (ds >> v) shape.push_back(v);
    keys[line.substr(0, space)] = shape;
  }
  return keys;
}

bool is_unused_michelangelo(const std::string& key) {
  for (const char* p : {"conditioner.point_encoder.model.shape_model.pre_kl.", "conditioner.point_encoder.model.shape_model.post_kl.",
                        "conditioner.point_encoder.model.shape_model.transformer.", "conditioner.point_encoder.model.shape_model.geo_decoder.",
                        "conditioner.point_encoder.model.shape_projection"}) {
    if (key.rfind(p, 0) == 0) return true;
  }
  return false;
}

TEST(ConfigTensors, DeepMeshKeysMatchCheckpointList) {
  auto keys = deepmesh_keys();
  ASSERT_FALSE(keys.empty()) << "tests/data/deepmesh-state-dict-keys.txt is missing";
  ASSERT_EQ(keys.size(), 558u);
  std::map<std::string, std::vector<int64_t>> used;
  for (const auto& [k, shape] : keys) {
    if (!is_unused_michelangelo(k)) used[k] = shape;
  }
  const auto tensors = expected_tensors(preset("deepmesh-0.5b"));
  std::map<std::string, std::vector<int64_t>> ours;
  for (const TensorSpec& t : tensors) {
    EXPECT_TRUE(ours.emplace(t.name, t.shape).second) << "duplicate " << t.name;
  }
  EXPECT_EQ(ours, used);
}

TEST(ConfigTensors, ExtensionTensors) {
  ModelConfig c = preset("tiny");
  const size_t base = expected_tensors(c).size();
  c.extensions.global_condition = true;
  c.extensions.boundary_gru = true;
  c.extensions.gru_hidden = 8;
  c.extensions.boundary_prefix = true;
  ASSERT_TRUE(validate_config(c).ok());
  const auto t = expected_tensors(c);
  ASSERT_EQ(t.size(), base + 8);
  std::map<std::string, std::vector<int64_t>> m;
  for (const auto& s : t) m[s.name] = s.shape;
  EXPECT_EQ(m["global_condition.proj.weight"], (std::vector<int64_t>{16, 16}));
  EXPECT_EQ(m["global_condition.proj.bias"], (std::vector<int64_t>{16}));
  EXPECT_EQ(m["boundary_gru.gru.weight_ih_l0"], (std::vector<int64_t>{24, 16}));
  EXPECT_EQ(m["boundary_gru.gru.weight_hh_l0"], (std::vector<int64_t>{24, 8}));
  EXPECT_EQ(m["boundary_gru.gru.bias_ih_l0"], (std::vector<int64_t>{24}));
  EXPECT_EQ(m["boundary_gru.gru.bias_hh_l0"], (std::vector<int64_t>{24}));
  EXPECT_EQ(m["boundary_gru.proj.weight"], (std::vector<int64_t>{16, 8}));
  EXPECT_EQ(m["boundary_gru.proj.bias"], (std::vector<int64_t>{16}));
  EXPECT_EQ(c.context_tokens(), 17 + 17 + 1);
}

TEST(ConfigTensors, Prefixes) {
  EXPECT_EQ(hourglass_prefix(0), "transformer.h");
  EXPECT_EQ(hourglass_prefix(2), "transformer.h.hourglass.hourglass");
  EXPECT_EQ(decoder_block_prefix(1, true, 3), "transformer.h.hourglass.post_layer.3");
  EXPECT_EQ(decoder_block_prefix(0, false, 0), "transformer.h.pre_layer.0");
}

TEST(ConfigTensors, FourLevelsGeneralise) {
  ModelConfig c = preset("tiny");
  c.decoder.levels = {{1, 1, 2}, {1, 1, 2}, {1, 1, 2}, {1, 0, 0}};
  c.decoder.window = 96;
  c.decoder.slide = 48;
  ASSERT_TRUE(validate_config(c).ok()) << validate_config(c).message();
  std::set<std::string> names;
  for (const auto& t : expected_tensors(c)) names.insert(t.name);
  EXPECT_TRUE(names.count("transformer.h.hourglass.hourglass.hourglass.pre_layer.0.norm_1.weight"));
  EXPECT_TRUE(names.count("transformer.h.hourglass.hourglass.downsample.proj.weight"));
  EXPECT_FALSE(names.count("transformer.h.hourglass.hourglass.hourglass.downsample.proj.weight"));
}

json tiny_json() {
  json j;
  config_to_json(preset("tiny"), j);
  return j;
}

struct JsonCase {
  const char* what;
  std::function<void(json&)> edit;
  const char* expected;  // substring of the message
};

TEST(ConfigJson, ErrorsNameTheKey) {
  const std::vector<JsonCase> cases = {
      {"missing n_embd", [](json& j) { j["decoder"].erase("n_embd"); }, "config.decoder.n_embd: missing"},
      {"missing decoder", [](json& j) { j.erase("decoder"); }, "config.decoder: missing"},
      {"string int", [](json& j) { j["decoder"]["n_head"] = "2"; }, "config.decoder.n_head: expected an integer"},
      {"float int", [](json& j) { j["decoder"]["n_head"] = 2.5; }, "config.decoder.n_head: expected an integer"},
      {"huge int", [](json& j) { j["decoder"]["window"] = 1ULL << 40; }, "config.decoder.window: integer out of range"},
      {"negative", [](json& j) { j["encoder"]["n_layers"] = -1; }, "config.encoder.n_layers"},
      {"levels not array", [](json& j) { j["decoder"]["levels"] = 3; }, "config.decoder.levels: expected an array"},
      {"level missing", [](json& j) { j["decoder"]["levels"][1].erase("shorten"); }, "config.decoder.levels[1].shorten: missing"},
      {"bad bool", [](json& j) { j["extensions"]["boundary_gru"] = 1; }, "config.extensions.boundary_gru: expected true or false"},
      {"bad frame", [](json& j) { j["extensions"]["global_frame"] = "world"; }, "config.extensions.global_frame"},
      {"gru no hidden", [](json& j) { j["extensions"]["boundary_gru"] = true; }, "config.extensions.gru_hidden"},
      {"arch", [](json& j) { j["architecture"] = "llama"; }, "config.architecture"},
      {"input features", [](json& j) { j["encoder"]["input_features"] = 51; }, "config.encoder.input_features"},
      {"nan float", [](json& j) { j["decoder"]["norm_eps"] = -1.0; }, "config.decoder.norm_eps"},
      {"not object", [](json& j) { j = json::array(); }, "config: expected a JSON object"},
  };
  for (const JsonCase& tc : cases) {
    json j = tiny_json();
    tc.edit(j);
    auto c = config_from_json(j);
    ASSERT_FALSE(c.ok()) << tc.what;
    EXPECT_EQ(c.status().code(), ErrorCode::model) << tc.what;
    EXPECT_NE(c.status().message().find(tc.expected), std::string::npos) << tc.what << ": " << c.status().message();
    EXPECT_EQ(c.status().message().find('\n'), std::string::npos) << tc.what;
  }
  EXPECT_FALSE(config_from_json_text("{\"decoder\": ").ok());
}

struct ValidateCase {
  const char* what;
  std::function<void(ModelConfig&)> edit;
  const char* field;
};

TEST(ConfigValidate, RejectsInconsistentConfigs) {
  const std::vector<ValidateCase> cases = {
      {"heads", [](ModelConfig& c) { c.decoder.n_head = 3; }, "decoder.n_embd"},
      {"odd head", [](ModelConfig& c) { c.decoder.n_embd = 14; c.decoder.head_size = 7; }, "decoder.head_size"},
      {"no levels", [](ModelConfig& c) { c.decoder.levels.clear(); }, "decoder.levels"},
      {"too many levels", [](ModelConfig& c) { c.decoder.levels.assign(9, {1, 1, 2}); }, "decoder.levels"},
      {"inner shorten", [](ModelConfig& c) { c.decoder.levels.back().shorten = 3; }, "levels[2].shorten"},
      {"inner post", [](ModelConfig& c) { c.decoder.levels.back().n_post = 1; }, "levels[2].n_post"},
      {"outer shorten 1", [](ModelConfig& c) { c.decoder.levels[0].shorten = 1; }, "levels[0].shorten"},
      {"inner empty", [](ModelConfig& c) { c.decoder.levels.back().n_pre = 0; }, "levels[2].n_pre"},
      {"huge blocks", [](ModelConfig& c) { c.decoder.levels[0].n_pre = 100000; }, "levels[0].n_pre"},
      {"window mult", [](ModelConfig& c) { c.decoder.window = 91; }, "window/slide"},
      {"slide mult", [](ModelConfig& c) { c.decoder.slide = 40; }, "window/slide"},
      {"slide > window", [](ModelConfig& c) { c.decoder.slide = 99; }, "decoder.slide"},
      {"vocab", [](ModelConfig& c) { c.decoder.vocab_size = 4739; }, "decoder.vocab_size"},
      {"bos", [](ModelConfig& c) { c.vocab.bos = 0; }, "vocab.bos"},
      {"cube", [](ModelConfig& c) { c.vocab.n_patch = 63; }, "vocab"},
      {"quant", [](ModelConfig& c) { c.vocab.quant_levels = 256; }, "vocab.quant_levels"},
      {"enc heads", [](ModelConfig& c) { c.encoder.n_head = 5; }, "encoder.width"},
      {"enc width", [](ModelConfig& c) { c.encoder.width = 0; }, "encoder.width"},
      {"eps", [](ModelConfig& c) { c.decoder.norm_eps = 0.0f; }, "decoder.norm_eps"},
      {"rope", [](ModelConfig& c) { c.decoder.rope_base = -1.0f; }, "decoder.rope_base"},
      {"gru", [](ModelConfig& c) { c.extensions.boundary_gru = true; c.extensions.gru_hidden = 0; }, "extensions.gru_hidden"},
      {"boundary", [](ModelConfig& c) { c.extensions.max_boundary_faces = -1; }, "extensions.max_boundary_faces"},
  };
  for (const ValidateCase& tc : cases) {
    ModelConfig c = preset("tiny");
    tc.edit(c);
    const Status s = validate_config(c);
    ASSERT_FALSE(s.ok()) << tc.what;
    EXPECT_NE(s.message().find(tc.field), std::string::npos) << tc.what << ": " << s.message();
  }
}

// A config is validated where a ValidConfig is made and nowhere downstream: what a model load
// goes through (bind_weights, Model::create) takes a ValidConfig, which nothing converts to.
static_assert(!std::is_convertible_v<ModelConfig, ValidConfig>);
static_assert(!std::is_constructible_v<ValidConfig, ModelConfig>);
static_assert(std::is_convertible_v<const ValidConfig&, const ModelConfig&>);
static_assert(!std::is_invocable_v<decltype(&bind_weights), const ModelConfig&, const TensorSource&>);
static_assert(std::is_invocable_v<decltype(&bind_weights), const ValidConfig&, const TensorSource&>);

TEST(ValidConfig, MadeOnlyFromAValidConfig) {
  ModelConfig c = preset("tiny");
  auto v = ValidConfig::make(c);
  ASSERT_TRUE(v.ok()) << v.status().message();
  EXPECT_TRUE(v->get() == c);
  EXPECT_EQ((*v)->decoder.n_embd, 16);
  c.decoder.n_head = 3;
  auto bad = ValidConfig::make(c);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), ErrorCode::model);
  EXPECT_EQ(bad.status().message(), validate_config(c).message());
}

}  // namespace
}  // namespace mm
