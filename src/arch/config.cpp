// Presets, validation and JSON mapping of a ModelConfig.
#include "meshmosaic/arch/config.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <nlohmann/json.hpp>

namespace mm {

namespace {

using json = nlohmann::json;

// Upper bounds that keep every derived size (tensor bytes, KV caches, tensor counts) far below
// 64-bit overflow, whatever a file says. DeepMesh is well inside all of them.
constexpr int kMaxWidth = 16384;
constexpr int kMaxHeads = 1024;
constexpr int kMaxIntermediate = 1 << 17;
constexpr int kMaxVocab = 1 << 20;
constexpr int kMaxLevels = 8;
constexpr int kMaxBlocksPerStack = 256;
constexpr int kMaxShorten = 64;
constexpr int kMaxWindow = 1 << 24;
constexpr int kMaxLatents = 1 << 16;
constexpr int kMaxFreqs = 32;
constexpr int kMaxPointFeats = 64;
constexpr int kMaxMlpRatio = 64;
constexpr int kMaxPoints = 1 << 22;
constexpr int kMaxBoundaryFaces = 1 << 20;
constexpr int kMaxQuantLevels = 1 << 16;

std::string fmt_float(float v) {
  // Shortest decimal that reads back as the same float, so 1e-5f is written "1e-05".
  char buf[64];
  for (int precision = 6; precision <= 9; ++precision) {
    std::snprintf(buf, sizeof(buf), "%.*g", precision, static_cast<double>(v));
    if (std::strtof(buf, nullptr) == v) break;
  }
  return buf;
}

double float_to_json(float v) { return std::strtod(fmt_float(v).c_str(), nullptr); }

Status range_error(const std::string& field, long long value, long long lo, long long hi) {
  return model_error("config." + field + ": " + std::to_string(value) + " is outside [" + std::to_string(lo) +
                     ", " + std::to_string(hi) + "]");
}

Status check_range(const std::string& field, long long value, long long lo, long long hi) {
  if (value < lo || value > hi) return range_error(field, value, lo, hi);
  return {};
}

Status check_positive_float(const std::string& field, float value, float hi) {
  if (!std::isfinite(value) || value <= 0.0f || value > hi) {
    return model_error("config." + field + ": " + fmt_float(value) + " must be finite, > 0 and <= " + fmt_float(hi));
  }
  return {};
}

// Is n = c^3 for an integer c? Returns c or 0.
int cube_root(int n) {
  for (int c = 1; static_cast<long long>(c) * c * c <= n; ++c) {
    if (c * c * c == n) return c;
  }
  return 0;
}

// ---- JSON readers: each names the full key path on failure --------------------------------

class Reader {
 public:
  Reader(const json& obj, std::string path) : obj_(obj), path_(std::move(path)) {}

  const json* find(const char* key) const {
    if (!obj_.is_object()) return nullptr;
    auto it = obj_.find(key);
    return it == obj_.end() ? nullptr : &*it;
  }
  std::string key_path(const char* key) const { return path_.empty() ? key : path_ + "." + key; }

  Status get_int(const char* key, int& out, bool required = true) const {
    const json* v = find(key);
    if (v == nullptr) return required ? missing(key) : Status{};
    if (!v->is_number_integer()) return model_error("config." + key_path(key) + ": expected an integer");
    if (v->is_number_unsigned()) {
      const auto u = v->get<uint64_t>();
      if (u > static_cast<uint64_t>(std::numeric_limits<int>::max())) return too_big(key);
      out = static_cast<int>(u);
    } else {
      const auto s = v->get<int64_t>();
      if (s < std::numeric_limits<int>::min() || s > std::numeric_limits<int>::max()) return too_big(key);
      out = static_cast<int>(s);
    }
    return {};
  }
  Status get_float(const char* key, float& out, bool required = true) const {
    const json* v = find(key);
    if (v == nullptr) return required ? missing(key) : Status{};
    if (!v->is_number()) return model_error("config." + key_path(key) + ": expected a number");
    const double d = v->get<double>();
    if (!std::isfinite(d) || std::fabs(d) > 3.0e38) return model_error("config." + key_path(key) + ": number out of range");
    out = static_cast<float>(d);
    return {};
  }
  Status get_bool(const char* key, bool& out, bool required = true) const {
    const json* v = find(key);
    if (v == nullptr) return required ? missing(key) : Status{};
    if (!v->is_boolean()) return model_error("config." + key_path(key) + ": expected true or false");
    out = v->get<bool>();
    return {};
  }
  Status get_string(const char* key, std::string& out, bool required = true) const {
    const json* v = find(key);
    if (v == nullptr) return required ? missing(key) : Status{};
    if (!v->is_string()) return model_error("config." + key_path(key) + ": expected a string");
    out = v->get<std::string>();
    return {};
  }
  Result<Reader> object(const char* key, bool required = true) const {
    const json* v = find(key);
    if (v == nullptr) {
      if (required) return missing(key);
      return Reader(empty_object(), key_path(key));
    }
    if (!v->is_object()) return model_error("config." + key_path(key) + ": expected an object");
    return Reader(*v, key_path(key));
  }

 private:
  static const json& empty_object() {
    static const json empty = json::object();
    return empty;
  }
  Status missing(const char* key) const { return model_error("config." + key_path(key) + ": missing"); }
  Status too_big(const char* key) const { return model_error("config." + key_path(key) + ": integer out of range"); }

  const json& obj_;
  std::string path_;
};

}  // namespace

int ModelConfig::n_blocks() const {
  int n = 0;
  for (const HourglassLevel& lv : decoder.levels) n += lv.n_pre + lv.n_post;
  return n;
}

// ---- presets --------------------------------------------------------------------------------

std::vector<std::string> preset_names() { return {"tiny", "small", "deepmesh-0.5b"}; }

Result<ModelConfig> preset_config(std::string_view name) {
  ModelConfig c;  // the struct defaults are DeepMesh 0.5B
  if (name == "deepmesh-0.5b") return c;
  if (name == "tiny") {
    // Every width differs from the others (16, 40, 24, 20) so a transposed or mixed-up
    // tensor fails a shape check instead of passing silently.
    c.decoder.n_embd = 16;
    c.decoder.n_head = 2;
    c.decoder.head_size = 8;
    c.decoder.intermediate_size = 40;
    c.decoder.levels = {{1, 1, 3}, {1, 1, 3}, {2, 0, 0}};
    c.decoder.window = 90;
    c.decoder.slide = 45;
    c.encoder.width = 24;
    c.encoder.n_head = 2;
    c.encoder.n_latents = 16;
    c.encoder.n_layers = 1;
    c.encoder.mlp_ratio = 2;
    c.encoder.cond_dim = 20;
    c.encoder.n_points = 256;
    return c;
  }
  if (name == "small") {
    c.decoder.n_embd = 128;
    c.decoder.n_head = 4;
    c.decoder.head_size = 32;
    c.decoder.intermediate_size = 512;
    c.decoder.levels = {{2, 2, 3}, {2, 2, 3}, {2, 0, 0}};
    c.decoder.window = 1800;
    c.decoder.slide = 900;
    c.encoder.width = 96;
    c.encoder.n_head = 4;
    c.encoder.n_latents = 64;
    c.encoder.n_layers = 2;
    c.encoder.cond_dim = 112;
    c.encoder.n_points = 4096;
    return c;
  }
  std::string known;
  for (const std::string& n : preset_names()) known += (known.empty() ? "" : ", ") + n;
  return usage_error("unknown preset '" + std::string(name) + "' (known: " + known + ")");
}

int default_gru_hidden(const ModelConfig& config) { return config.decoder.n_embd / 2 > 0 ? config.decoder.n_embd / 2 : 1; }

Status enable_extensions(ModelConfig& config, std::string_view list, int gru_hidden) {
  if (list.empty() || list == "none") return {};
  size_t start = 0;
  while (start <= list.size()) {
    const size_t comma = list.find(',', start);
    const std::string_view item = list.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
    if (item == "gru") {
      config.extensions.boundary_gru = true;
      config.extensions.gru_hidden = gru_hidden > 0 ? gru_hidden : default_gru_hidden(config);
    } else if (item == "global") {
      config.extensions.global_condition = true;
    } else if (item == "prefix") {
      config.extensions.boundary_prefix = true;
    } else {
      return usage_error("unknown extension '" + std::string(item) + "' (known: gru, global, prefix)");
    }
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return {};
}

// ---- validation ----------------------------------------------------------------------------

Status validate_config(const ModelConfig& c) {
  if (c.architecture != "meshmosaic-hourglass") {
    return model_error("config.architecture: '" + c.architecture + "' is not 'meshmosaic-hourglass'");
  }
  const DecoderConfig& d = c.decoder;
  MM_RETURN_IF_ERROR(check_range("decoder.n_embd", d.n_embd, 2, kMaxWidth));
  MM_RETURN_IF_ERROR(check_range("decoder.n_head", d.n_head, 1, kMaxHeads));
  MM_RETURN_IF_ERROR(check_range("decoder.head_size", d.head_size, 2, kMaxWidth));
  if (d.head_size % 2 != 0) {
    return model_error("config.decoder.head_size: " + std::to_string(d.head_size) + " must be even (RoPE rotates halves)");
  }
  if (static_cast<long long>(d.n_head) * d.head_size != d.n_embd) {
    return model_error("config.decoder.n_embd: " + std::to_string(d.n_embd) + " != n_head " + std::to_string(d.n_head) +
                       " * head_size " + std::to_string(d.head_size));
  }
  MM_RETURN_IF_ERROR(check_range("decoder.intermediate_size", d.intermediate_size, 1, kMaxIntermediate));
  MM_RETURN_IF_ERROR(check_range("decoder.vocab_size", d.vocab_size, 3, kMaxVocab));
  MM_RETURN_IF_ERROR(check_positive_float("decoder.rope_base", d.rope_base, 1e30f));
  MM_RETURN_IF_ERROR(check_positive_float("decoder.norm_eps", d.norm_eps, 1.0f));

  const int n_levels = c.n_levels();
  MM_RETURN_IF_ERROR(check_range("decoder.levels (count)", n_levels, 1, kMaxLevels));
  long long total_shorten = 1;
  for (int l = 0; l < n_levels; ++l) {
    const HourglassLevel& lv = d.levels[static_cast<size_t>(l)];
    const std::string f = "decoder.levels[" + std::to_string(l) + "].";
    const bool innermost = l + 1 == n_levels;
    MM_RETURN_IF_ERROR(check_range(f + "n_pre", lv.n_pre, innermost ? 1 : 0, kMaxBlocksPerStack));
    if (innermost) {
      if (lv.n_post != 0) return model_error("config." + f + "n_post: the innermost level has no post-blocks (must be 0)");
      if (lv.shorten != 0) return model_error("config." + f + "shorten: the innermost level does not shorten (must be 0)");
    } else {
      MM_RETURN_IF_ERROR(check_range(f + "n_post", lv.n_post, 0, kMaxBlocksPerStack));
      MM_RETURN_IF_ERROR(check_range(f + "shorten", lv.shorten, 2, kMaxShorten));
      total_shorten *= lv.shorten;
      if (total_shorten > kMaxWindow) return model_error("config.decoder.levels: total shortening factor is too large");
    }
  }
  MM_RETURN_IF_ERROR(check_range("decoder.window", d.window, 1, kMaxWindow));
  MM_RETURN_IF_ERROR(check_range("decoder.slide", d.slide, 1, d.window));
  // Window starts must stay multiples of the total shortening so that every level's grouping
  // restarts on a group boundary after a slide.
  if (d.window % total_shorten != 0 || d.slide % total_shorten != 0) {
    return model_error("config.decoder.window/slide: " + std::to_string(d.window) + "/" + std::to_string(d.slide) +
                       " must be multiples of the total shortening factor " + std::to_string(total_shorten));
  }

  const EncoderConfig& e = c.encoder;
  MM_RETURN_IF_ERROR(check_range("encoder.width", e.width, 1, kMaxWidth));
  MM_RETURN_IF_ERROR(check_range("encoder.n_head", e.n_head, 1, kMaxHeads));
  if (e.width % e.n_head != 0) {
    return model_error("config.encoder.width: " + std::to_string(e.width) + " is not a multiple of n_head " +
                       std::to_string(e.n_head));
  }
  MM_RETURN_IF_ERROR(check_range("encoder.n_latents", e.n_latents, 1, kMaxLatents));
  MM_RETURN_IF_ERROR(check_range("encoder.n_layers", e.n_layers, 0, kMaxBlocksPerStack));
  MM_RETURN_IF_ERROR(check_range("encoder.n_freqs", e.n_freqs, 0, kMaxFreqs));
  MM_RETURN_IF_ERROR(check_range("encoder.point_feats", e.point_feats, 0, kMaxPointFeats));
  MM_RETURN_IF_ERROR(check_range("encoder.mlp_ratio", e.mlp_ratio, 1, kMaxMlpRatio));
  MM_RETURN_IF_ERROR(check_positive_float("encoder.norm_eps", e.norm_eps, 1.0f));
  MM_RETURN_IF_ERROR(check_range("encoder.cond_dim", e.cond_dim, 1, kMaxWidth));
  MM_RETURN_IF_ERROR(check_range("encoder.n_points", e.n_points, 1, kMaxPoints));

  const ExtensionsConfig& x = c.extensions;
  if (x.boundary_gru) {
    MM_RETURN_IF_ERROR(check_range("extensions.gru_hidden", x.gru_hidden, 1, kMaxWidth));
  } else {
    MM_RETURN_IF_ERROR(check_range("extensions.gru_hidden", x.gru_hidden, 0, kMaxWidth));
  }
  MM_RETURN_IF_ERROR(check_range("extensions.max_boundary_faces", x.max_boundary_faces, 0, kMaxBoundaryFaces));
  if (x.global_frame != "shape" && x.global_frame != "patch") {
    return model_error("config.extensions.global_frame: '" + x.global_frame + "' is not 'shape' or 'patch'");
  }

  const VocabConfig& v = c.vocab;
  MM_RETURN_IF_ERROR(check_range("vocab.quant_levels", v.quant_levels, 2, kMaxQuantLevels));
  MM_RETURN_IF_ERROR(check_range("vocab.n_patch", v.n_patch, 1, kMaxVocab));
  MM_RETURN_IF_ERROR(check_range("vocab.n_block", v.n_block, 1, kMaxVocab));
  MM_RETURN_IF_ERROR(check_range("vocab.n_offset", v.n_offset, 1, kMaxVocab));
  const int cp = cube_root(v.n_patch), cb = cube_root(v.n_block), co = cube_root(v.n_offset);
  if (cp == 0 || cb == 0 || co == 0) return model_error("config.vocab: n_patch, n_block and n_offset must be cubes");
  if (static_cast<long long>(cp) * cb * co != v.quant_levels) {
    return model_error("config.vocab.quant_levels: " + std::to_string(v.quant_levels) + " != " + std::to_string(cp) +
                       " * " + std::to_string(cb) + " * " + std::to_string(co) + " cells per axis");
  }
  const long long expected_vocab = 2LL * v.n_patch + v.n_block + v.n_offset + 2;
  if (expected_vocab != d.vocab_size) {
    return model_error("config.decoder.vocab_size: " + std::to_string(d.vocab_size) + " != 2*n_patch + n_block + n_offset + 2 = " +
                       std::to_string(expected_vocab));
  }
  if (v.bos != d.vocab_size - 2 || v.eos != d.vocab_size - 1) {
    return model_error("config.vocab.bos/eos: " + std::to_string(v.bos) + "/" + std::to_string(v.eos) + " must be " +
                       std::to_string(d.vocab_size - 2) + "/" + std::to_string(d.vocab_size - 1));
  }
  return {};
}

// ---- JSON -------------------------------------------------------------------------------------

void config_to_json(const ModelConfig& c, json& out) {
  out = json::object();
  out["architecture"] = c.architecture;
  const DecoderConfig& d = c.decoder;
  json levels = json::array();
  for (const HourglassLevel& lv : d.levels) levels.push_back({{"n_pre", lv.n_pre}, {"n_post", lv.n_post}, {"shorten", lv.shorten}});
  out["decoder"] = {{"n_embd", d.n_embd},
                    {"n_head", d.n_head},
                    {"head_size", d.head_size},
                    {"intermediate_size", d.intermediate_size},
                    {"vocab_size", d.vocab_size},
                    {"levels", levels},
                    {"rope_base", float_to_json(d.rope_base)},
                    {"rope_bf16", d.rope_bf16},
                    {"norm_eps", float_to_json(d.norm_eps)},
                    {"window", d.window},
                    {"slide", d.slide}};
  const EncoderConfig& e = c.encoder;
  out["encoder"] = {{"width", e.width},
                    {"n_head", e.n_head},
                    {"n_latents", e.n_latents},
                    {"n_layers", e.n_layers},
                    {"n_freqs", e.n_freqs},
                    {"include_pi", e.include_pi},
                    {"point_feats", e.point_feats},
                    {"input_features", e.input_features()},
                    {"mlp_ratio", e.mlp_ratio},
                    {"norm_eps", float_to_json(e.norm_eps)},
                    {"cond_dim", e.cond_dim},
                    {"n_points", e.n_points}};
  const ExtensionsConfig& x = c.extensions;
  out["extensions"] = {{"global_condition", x.global_condition},
                       {"boundary_gru", x.boundary_gru},
                       {"gru_hidden", x.gru_hidden},
                       {"boundary_prefix", x.boundary_prefix},
                       {"max_boundary_faces", x.max_boundary_faces},
                       {"global_frame", x.global_frame}};
  const VocabConfig& v = c.vocab;
  out["vocab"] = {{"n_patch", v.n_patch}, {"n_block", v.n_block}, {"n_offset", v.n_offset},
                  {"bos", v.bos},         {"eos", v.eos},         {"quant_levels", v.quant_levels},
                  {"decode_swap_xz", v.decode_swap_xz}};
}

std::string config_to_json_text(const ModelConfig& config, int indent) {
  json j;
  config_to_json(config, j);
  return j.dump(indent);
}

Result<ModelConfig> config_from_json(const json& in) {
  if (!in.is_object()) return model_error("config: expected a JSON object");
  ModelConfig c;
  const Reader root(in, "");
  MM_RETURN_IF_ERROR(root.get_string("architecture", c.architecture));

  MM_ASSIGN_OR_RETURN(const Reader d, root.object("decoder"));
  DecoderConfig& dc = c.decoder;
  MM_RETURN_IF_ERROR(d.get_int("n_embd", dc.n_embd));
  MM_RETURN_IF_ERROR(d.get_int("n_head", dc.n_head));
  MM_RETURN_IF_ERROR(d.get_int("head_size", dc.head_size));
  MM_RETURN_IF_ERROR(d.get_int("intermediate_size", dc.intermediate_size));
  MM_RETURN_IF_ERROR(d.get_int("vocab_size", dc.vocab_size));
  const json* levels = d.find("levels");
  if (levels == nullptr) return model_error("config.decoder.levels: missing");
  if (!levels->is_array()) return model_error("config.decoder.levels: expected an array");
  if (levels->size() > static_cast<size_t>(kMaxLevels)) {
    return model_error("config.decoder.levels: " + std::to_string(levels->size()) + " levels, at most " +
                       std::to_string(kMaxLevels));
  }
  dc.levels.clear();
  for (size_t i = 0; i < levels->size(); ++i) {
    const std::string path = "decoder.levels[" + std::to_string(i) + "]";
    if (!(*levels)[i].is_object()) return model_error("config." + path + ": expected an object");
    const Reader lr((*levels)[i], path);
    HourglassLevel lv;
    MM_RETURN_IF_ERROR(lr.get_int("n_pre", lv.n_pre));
    MM_RETURN_IF_ERROR(lr.get_int("n_post", lv.n_post));
    MM_RETURN_IF_ERROR(lr.get_int("shorten", lv.shorten));
    dc.levels.push_back(lv);
  }
  MM_RETURN_IF_ERROR(d.get_float("rope_base", dc.rope_base));
  MM_RETURN_IF_ERROR(d.get_bool("rope_bf16", dc.rope_bf16));
  MM_RETURN_IF_ERROR(d.get_float("norm_eps", dc.norm_eps));
  MM_RETURN_IF_ERROR(d.get_int("window", dc.window));
  MM_RETURN_IF_ERROR(d.get_int("slide", dc.slide));

  MM_ASSIGN_OR_RETURN(const Reader e, root.object("encoder"));
  EncoderConfig& ec = c.encoder;
  MM_RETURN_IF_ERROR(e.get_int("width", ec.width));
  MM_RETURN_IF_ERROR(e.get_int("n_head", ec.n_head));
  MM_RETURN_IF_ERROR(e.get_int("n_latents", ec.n_latents));
  MM_RETURN_IF_ERROR(e.get_int("n_layers", ec.n_layers));
  MM_RETURN_IF_ERROR(e.get_int("n_freqs", ec.n_freqs));
  MM_RETURN_IF_ERROR(e.get_bool("include_pi", ec.include_pi));
  MM_RETURN_IF_ERROR(e.get_int("point_feats", ec.point_feats));
  MM_RETURN_IF_ERROR(e.get_int("mlp_ratio", ec.mlp_ratio));
  MM_RETURN_IF_ERROR(e.get_float("norm_eps", ec.norm_eps));
  MM_RETURN_IF_ERROR(e.get_int("cond_dim", ec.cond_dim));
  MM_RETURN_IF_ERROR(e.get_int("n_points", ec.n_points));

  // Extensions are optional as a whole and key by key: absent means off.
  MM_ASSIGN_OR_RETURN(const Reader x, root.object("extensions", /*required=*/false));
  ExtensionsConfig& xc = c.extensions;
  MM_RETURN_IF_ERROR(x.get_bool("global_condition", xc.global_condition, false));
  MM_RETURN_IF_ERROR(x.get_bool("boundary_gru", xc.boundary_gru, false));
  MM_RETURN_IF_ERROR(x.get_int("gru_hidden", xc.gru_hidden, false));
  MM_RETURN_IF_ERROR(x.get_bool("boundary_prefix", xc.boundary_prefix, false));
  MM_RETURN_IF_ERROR(x.get_int("max_boundary_faces", xc.max_boundary_faces, false));
  MM_RETURN_IF_ERROR(x.get_string("global_frame", xc.global_frame, false));

  MM_ASSIGN_OR_RETURN(const Reader v, root.object("vocab"));
  VocabConfig& vc = c.vocab;
  MM_RETURN_IF_ERROR(v.get_int("n_patch", vc.n_patch));
  MM_RETURN_IF_ERROR(v.get_int("n_block", vc.n_block));
  MM_RETURN_IF_ERROR(v.get_int("n_offset", vc.n_offset));
  MM_RETURN_IF_ERROR(v.get_int("bos", vc.bos));
  MM_RETURN_IF_ERROR(v.get_int("eos", vc.eos));
  MM_RETURN_IF_ERROR(v.get_int("quant_levels", vc.quant_levels));
  MM_RETURN_IF_ERROR(v.get_bool("decode_swap_xz", vc.decode_swap_xz, false));

  MM_RETURN_IF_ERROR(validate_config(c));
  // Derived values written for readers are checked, not trusted.
  int input_features = 0;
  MM_RETURN_IF_ERROR(e.get_int("input_features", input_features, false));
  if (e.find("input_features") != nullptr && input_features != ec.input_features()) {
    return model_error("config.encoder.input_features: " + std::to_string(input_features) + " != 3 + 6*n_freqs + point_feats = " +
                       std::to_string(ec.input_features()));
  }
  return c;
}

Result<ModelConfig> config_from_json_text(std::string_view text) {
  json j = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return model_error("config: invalid JSON");
  return config_from_json(j);
}

}  // namespace mm
