// The "config" object of a .mmw header: the text written for every preset, round trips, and the
// one-line error for each key's range, type and absence. The key list below is written out on
// its own (not taken from the schema table) so that a wrong row in the table fails here.
#include <gtest/gtest.h>

#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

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

// The variant saved as tests/data/config/<preset>+extensions.json: every extension on, and the
// optional keys away from their defaults.
ModelConfig with_extensions(ModelConfig c) {
  c.extensions.global_condition = true;
  c.extensions.boundary_gru = true;
  c.extensions.gru_hidden = default_gru_hidden(c);
  c.extensions.boundary_prefix = true;
  c.extensions.global_frame = "patch";
  c.extensions.max_boundary_faces = 300;
  c.vocab.decode_swap_xz = true;
  return c;
}

std::vector<std::pair<std::string, ModelConfig>> all_variants() {
  std::vector<std::pair<std::string, ModelConfig>> v;
  for (const std::string& name : preset_names()) {
    v.emplace_back(name, preset(name));
    v.emplace_back(name + "+extensions", with_extensions(preset(name)));
  }
  return v;
}

json to_json(const ModelConfig& c) {
  json j;
  config_to_json(c, j);
  return j;
}

// "decoder.levels[1].n_pre" -> "/decoder/levels/1/n_pre"
json::json_pointer pointer(const std::string& path) {
  std::string p = "/";
  for (char ch : path) {
    if (ch == '.' || ch == '[') {
      p += '/';
    } else if (ch != ']') {
      p += ch;
    }
  }
  return json::json_pointer(p);
}

void erase(json& j, const std::string& path) {
  const json::json_pointer p = pointer(path);
  j[p.parent_pointer()].erase(p.back());
}

std::string error_of(const json& j) {
  auto c = config_from_json(j);
  return c.ok() ? "ok" : c.status().message();
}

// ---- written text ---------------------------------------------------------------------------

// tests/data/config/*.json hold config_to_json_text's output at commit ea3cc96, before the JSON
// mapping was driven by the schema table; the text must not change (it is in every .mmw header).
TEST(ConfigJsonText, SameBytesAsTheSavedText) {
  for (const auto& [name, c] : all_variants()) {
    std::ifstream in(std::string(MM_TEST_DATA_DIR) + "/config/" + name + ".json");
    ASSERT_TRUE(in) << name << ".json is missing";
    std::stringstream saved;
    saved << in.rdbuf();
    EXPECT_EQ(config_to_json_text(c) + "\n", saved.str()) << name;
  }
  // Floats are written in their shortest form.
  EXPECT_NE(config_to_json_text(preset("tiny")).find("\"norm_eps\": 1e-05"), std::string::npos);
}

TEST(ConfigJsonText, EveryPresetRoundTrips) {
  for (const auto& [name, c] : all_variants()) {
    for (int indent : {-1, 2}) {  // the .mmw header is compact, `meshmosaic-weights info` indented
      const std::string text = config_to_json_text(c, indent);
      auto back = config_from_json_text(text);
      ASSERT_TRUE(back.ok()) << name << ": " << back.status().message();
      EXPECT_TRUE(back->get() == c) << name;
      EXPECT_EQ(config_to_json_text(*back, indent), text) << name;
      EXPECT_EQ(expected_tensors(*back).size(), expected_tensors(c).size()) << name;
    }
  }
}

// ---- every key ----------------------------------------------------------------------------------

enum class Kind { integer, number, boolean, text, array };

struct Key {
  std::string path;
  Kind kind;
  bool required;
  // Simple range: integers [lo, hi], numbers finite and in (0, hi]; none when hi < lo (the key
  // is checked by a rule relating it to other keys, or not at all).
  long long lo = 0;
  double hi = -1;
};

const Kind I = Kind::integer, F = Kind::number, B = Kind::boolean, S = Kind::text;

std::vector<Key> all_keys() {
  std::vector<Key> keys = {
      {"architecture", S, true},
      {"decoder.n_embd", I, true, 2, 16384},
      {"decoder.n_head", I, true, 1, 1024},
      {"decoder.head_size", I, true, 2, 16384},
      {"decoder.intermediate_size", I, true, 1, 131072},
      {"decoder.vocab_size", I, true, 3, 1048576},
      {"decoder.levels", Kind::array, true},
      {"decoder.rope_base", F, true, 0, 1e30},
      {"decoder.rope_bf16", B, true},
      {"decoder.norm_eps", F, true, 0, 1},
      {"decoder.window", I, true, 1, 16777216},
      {"decoder.slide", I, true},  // [1, window]
      {"encoder.width", I, true, 1, 16384},
      {"encoder.n_head", I, true, 1, 1024},
      {"encoder.n_latents", I, true, 1, 65536},
      {"encoder.n_layers", I, true, 0, 256},
      {"encoder.n_freqs", I, true, 0, 32},
      {"encoder.include_pi", B, true},
      {"encoder.point_feats", I, true, 0, 64},
      {"encoder.input_features", I, false},  // derived: checked against n_freqs, point_feats
      {"encoder.mlp_ratio", I, true, 1, 64},
      {"encoder.norm_eps", F, true, 0, 1},
      {"encoder.cond_dim", I, true, 1, 16384},
      {"encoder.n_points", I, true, 1, 4194304},
      {"extensions.global_condition", B, false},
      {"extensions.boundary_gru", B, false},
      {"extensions.gru_hidden", I, false},  // [1 or 0, 16384] as boundary_gru is on or off
      {"extensions.boundary_prefix", B, false},
      {"extensions.max_boundary_faces", I, false, 0, 1048576},
      {"extensions.global_frame", S, false},
      {"vocab.n_patch", I, true, 1, 1048576},
      {"vocab.n_block", I, true, 1, 1048576},
      {"vocab.n_offset", I, true, 1, 1048576},
      {"vocab.bos", I, true},  // vocab_size - 2
      {"vocab.eos", I, true},  // vocab_size - 1
      {"vocab.quant_levels", I, true, 2, 65536},
      {"vocab.decode_swap_xz", B, false},
  };
  for (int l = 0; l < 3; ++l) {  // the tiny preset's levels; their ranges depend on the position
    for (const char* k : {"n_pre", "n_post", "shorten"}) keys.push_back({"decoder.levels[" + std::to_string(l) + "]." + k, I, true});
  }
  return keys;
}

void leaf_paths(const json& j, const std::string& path, std::set<std::string>& out) {
  if (j.is_object()) {
    for (const auto& [k, v] : j.items()) leaf_paths(v, path.empty() ? k : path + "." + k, out);
  } else if (j.is_array()) {
    out.insert(path);
    for (size_t i = 0; i < j.size(); ++i) leaf_paths(j[i], path + "[" + std::to_string(i) + "]", out);
  } else {
    out.insert(path);
  }
}

// The list above covers every key the writer writes, and nothing else: a new field needs a row
// there too (its type, whether it is required, its range).
TEST(ConfigJsonKeys, ListCoversEveryWrittenKey) {
  std::set<std::string> written, listed;
  leaf_paths(to_json(preset("tiny")), "", written);
  for (const Key& k : all_keys()) listed.insert(k.path);
  EXPECT_EQ(written, listed);
}

TEST(ConfigJsonKeys, WrongTypeNamesTheKey) {
  const json base = to_json(preset("tiny"));
  for (const Key& k : all_keys()) {
    std::vector<json> wrong;
    std::string expected;
    switch (k.kind) {
      case Kind::integer: wrong = {"7", 2.5, true, nullptr, json::array()}; expected = "expected an integer"; break;
      case Kind::number: wrong = {"1", false, nullptr, json::object()}; expected = "expected a number"; break;
      case Kind::boolean: wrong = {1, "true", nullptr}; expected = "expected true or false"; break;
      case Kind::text: wrong = {3, true, nullptr, json::array({"shape"})}; expected = "expected a string"; break;
      case Kind::array: wrong = {3, "x", json::object()}; expected = "expected an array"; break;
    }
    for (const json& w : wrong) {
      json j = base;
      j[pointer(k.path)] = w;
      EXPECT_EQ(error_of(j), "config." + k.path + ": " + expected) << w.dump();
    }
  }
  // Objects on the way, optional ones included.
  for (const char* section : {"decoder", "encoder", "extensions", "vocab", "decoder.levels[1]"}) {
    json j = base;
    j[pointer(section)] = 3;
    EXPECT_EQ(error_of(j), "config." + std::string(section) + ": expected an object");
  }
  EXPECT_EQ(error_of(json::array()), "config: expected a JSON object");
  // Integers that do not fit an int, and numbers beyond float.
  json j = base;
  j["decoder"]["window"] = 1ULL << 40;
  EXPECT_EQ(error_of(j), "config.decoder.window: integer out of range");
  j = base;
  j["vocab"]["bos"] = -(1LL << 40);
  EXPECT_EQ(error_of(j), "config.vocab.bos: integer out of range");
  j = base;
  j["decoder"]["rope_base"] = 1e39;
  EXPECT_EQ(error_of(j), "config.decoder.rope_base: number out of range");
}

TEST(ConfigJsonKeys, MissingRequiredKeyNamesIt) {
  const ModelConfig tiny = preset("tiny");
  for (const Key& k : all_keys()) {
    json j = to_json(tiny);
    erase(j, k.path);
    if (k.required) {
      EXPECT_EQ(error_of(j), "config." + k.path + ": missing");
      continue;
    }
    // Optional: absent means the struct's default, which the tiny preset has.
    auto c = config_from_json(j);
    ASSERT_TRUE(c.ok()) << k.path << ": " << c.status().message();
    EXPECT_TRUE(c->get() == tiny) << k.path;
  }
  // A missing object is named itself; "extensions" may be absent as a whole.
  for (const char* section : {"decoder", "encoder", "vocab"}) {
    json j = to_json(tiny);
    j.erase(section);
    EXPECT_EQ(error_of(j), "config." + std::string(section) + ": missing");
  }
  json j = to_json(with_extensions(tiny));
  j.erase("extensions");
  j["vocab"].erase("decode_swap_xz");
  auto c = config_from_json(j);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_TRUE(c->get() == tiny);
}

TEST(ConfigJsonKeys, OptionalKeysFallBackToTheirDefaults) {
  const ModelConfig defaults;
  for (const char* path : {"extensions.global_condition", "extensions.boundary_gru", "extensions.boundary_prefix",
                           "extensions.max_boundary_faces", "extensions.global_frame", "vocab.decode_swap_xz"}) {
    json j = to_json(with_extensions(preset("tiny")));
    erase(j, path);
    auto c = config_from_json(j);
    ASSERT_TRUE(c.ok()) << path << ": " << c.status().message();
    EXPECT_EQ(to_json(*c)[pointer(path)], to_json(defaults)[pointer(path)]) << path;
  }
  // gru_hidden falls back to 0, which the GRU being on does not allow.
  json j = to_json(with_extensions(preset("tiny")));
  erase(j, "extensions.gru_hidden");
  EXPECT_EQ(error_of(j), "config.extensions.gru_hidden: 0 is outside [1, 16384]");
}

TEST(ConfigJsonKeys, UnknownKeysAreIgnored) {
  // Readers ignore keys they do not know (SPEC.md §3): a newer writer may add some.
  const ModelConfig tiny = preset("tiny");
  json j = to_json(tiny);
  j["future_key"] = {1, 2, 3};
  for (const char* section : {"decoder", "encoder", "extensions", "vocab"}) j[section]["future_key"] = {{"a", 1}};
  j["decoder"]["levels"][0]["future_key"] = "x";
  auto c = config_from_json(j);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_TRUE(c->get() == tiny);
  EXPECT_EQ(config_to_json_text(*c), config_to_json_text(tiny));  // and are not written back
}

std::string outside(const std::string& path, long long v, long long lo, long long hi) {
  return "config." + path + ": " + std::to_string(v) + " is outside [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
}

TEST(ConfigJsonKeys, EachRangeErrorNamesTheKeyAndTheRange) {
  const json base = to_json(preset("tiny"));
  for (const Key& k : all_keys()) {
    if (k.hi < k.lo) continue;
    const std::string& path = k.path;
    if (k.kind == Kind::integer) {
      const auto hi = static_cast<long long>(k.hi);
      for (long long v : {k.lo - 1, hi + 1, -(1LL << 31), (1LL << 31) - 1}) {
        json j = base;
        j[pointer(path)] = v;
        EXPECT_EQ(error_of(j), outside(path, v, k.lo, hi));
      }
      for (long long v : {k.lo, hi}) {  // the bounds are inside (another rule may still object)
        json j = base;
        j[pointer(path)] = v;
        EXPECT_EQ(error_of(j).rfind(outside(path, v, k.lo, hi), 0), std::string::npos) << path << " = " << v;
      }
    } else {
      ASSERT_EQ(k.kind, Kind::number) << path;
      const std::string bound = k.hi == 1 ? "1" : "1e+30";
      for (const auto& [v, text] : std::vector<std::pair<double, std::string>>{{0.0, "0"}, {-1.0, "-1"}, {k.hi * 2, k.hi == 1 ? "2" : "2e+30"}}) {
        json j = base;
        j[pointer(path)] = v;
        EXPECT_EQ(error_of(j), "config." + path + ": " + text + " must be finite, > 0 and <= " + bound);
      }
      json j = base;
      j[pointer(path)] = k.hi;
      EXPECT_EQ(error_of(j), "ok") << path;
    }
  }
  // Non-finite floats cannot be written in JSON, but a config built in code can hold them.
  ModelConfig c = preset("tiny");
  c.decoder.norm_eps = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(validate_config(c).message(), "config.decoder.norm_eps: nan must be finite, > 0 and <= 1");
  c = preset("tiny");
  c.encoder.norm_eps = std::numeric_limits<float>::infinity();
  EXPECT_EQ(validate_config(c).message(), "config.encoder.norm_eps: inf must be finite, > 0 and <= 1");

  // Keys with a fixed set of values.
  json j = base;
  j["architecture"] = "llama";
  EXPECT_EQ(error_of(j), "config.architecture: 'llama' is not 'meshmosaic-hourglass'");
  j = base;
  j["extensions"]["global_frame"] = "world";
  EXPECT_EQ(error_of(j), "config.extensions.global_frame: 'world' is not 'shape' or 'patch'");

  // Ranges that depend on other keys.
  j = base;
  j["decoder"]["slide"] = 0;
  EXPECT_EQ(error_of(j), outside("decoder.slide", 0, 1, 90));
  j["decoder"]["slide"] = 91;
  EXPECT_EQ(error_of(j), outside("decoder.slide", 91, 1, 90));
  j = base;
  j["extensions"]["gru_hidden"] = -1;
  EXPECT_EQ(error_of(j), outside("extensions.gru_hidden", -1, 0, 16384));
  j["extensions"]["boundary_gru"] = true;
  j["extensions"]["gru_hidden"] = 0;
  EXPECT_EQ(error_of(j), outside("extensions.gru_hidden", 0, 1, 16384));
  j = base;
  j["decoder"]["levels"][2]["n_pre"] = 0;
  EXPECT_EQ(error_of(j), outside("decoder.levels[2].n_pre", 0, 1, 256));
  j = base;
  j["decoder"]["levels"][0]["shorten"] = 65;
  EXPECT_EQ(error_of(j), outside("decoder.levels[0].shorten", 65, 2, 64));
  j = base;
  j["decoder"]["levels"] = json::array();
  EXPECT_EQ(error_of(j), outside("decoder.levels (count)", 0, 1, 8));
  j["decoder"]["levels"] = json::array();
  for (int i = 0; i < 9; ++i) j["decoder"]["levels"].push_back({{"n_pre", 1}, {"n_post", 1}, {"shorten", 2}});
  EXPECT_EQ(error_of(j), "config.decoder.levels: 9 levels, at most 8");
  // A derived key must agree with the keys it follows from.
  j = base;
  j["encoder"]["input_features"] = 51;
  EXPECT_EQ(error_of(j), "config.encoder.input_features: 51 != 3 + 6*n_freqs + point_feats = 54");
}

TEST(ConfigJsonKeys, ErrorsAreModelErrorsOnOneLine) {
  const json base = to_json(preset("tiny"));
  for (const Key& k : all_keys()) {
    json j = base;
    j[pointer(k.path)] = "\n";
    auto c = config_from_json(j);
    ASSERT_FALSE(c.ok()) << k.path;
    EXPECT_EQ(c.status().code(), ErrorCode::model) << k.path;
    EXPECT_EQ(c.status().message().find('\n'), std::string::npos) << k.path;
  }
  EXPECT_EQ(config_from_json_text("{\"decoder\": ").status().message(), "config: invalid JSON");
}

}  // namespace
}  // namespace mm
