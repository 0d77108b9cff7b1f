// The JSON schema of a ModelConfig, one row per key: its path below "config", the member it maps
// to (and so its type), whether it is required, and its range when that is a simple one.
// config_json.cpp reads and writes by walking these rows and config_validate.cpp checks their
// ranges, so a new field is one row here (plus its member in the struct). Rules that relate
// fields (divisibility, window vs levels, the vocabulary layout) stay code in config_validate.cpp.
// Shared by the config translation units only.
#pragma once

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <initializer_list>
#include <string>
#include <type_traits>

#include "meshmosaic/arch/config.h"

namespace mm::config_schema {

// Upper bounds that keep every derived size (tensor bytes, KV caches, tensor counts) far below
// 64-bit overflow, whatever a file says. DeepMesh is well inside all of them.
inline constexpr int kMaxWidth = 16384;
inline constexpr int kMaxHeads = 1024;
inline constexpr int kMaxIntermediate = 1 << 17;
inline constexpr int kMaxVocab = 1 << 20;
inline constexpr int kMaxLevels = 8;
inline constexpr int kMaxBlocksPerStack = 256;
inline constexpr int kMaxShorten = 64;
inline constexpr int kMaxWindow = 1 << 24;
inline constexpr int kMaxLatents = 1 << 16;
inline constexpr int kMaxFreqs = 32;
inline constexpr int kMaxPointFeats = 64;
inline constexpr int kMaxMlpRatio = 64;
inline constexpr int kMaxPoints = 1 << 22;
inline constexpr int kMaxBoundaryFaces = 1 << 20;
inline constexpr int kMaxQuantLevels = 1 << 16;

// Optional keys keep the struct's default when absent.
enum class Presence { required, optional };
inline constexpr Presence required = Presence::required;
inline constexpr Presence optional = Presence::optional;

// Row kinds; `path` is dotted below "config" ("decoder.n_embd"), as error messages print it.
struct IntKey {
  const char* path;
  Presence presence;
  long long lo = 1;
  long long hi = 0;  // hi < lo: no simple range, a cross-field rule checks the value
  bool has_range() const { return lo <= hi; }
};
struct FloatKey {  // finite, > 0 and <= max
  const char* path;
  Presence presence;
  float max;
};
struct BoolKey {
  const char* path;
  Presence presence;
};
struct TextKey {  // one of the listed values
  const char* path;
  Presence presence;
  std::initializer_list<const char*> one_of;
};
struct ListKey {  // an array of objects, each with its own rows (visit_fields of the element)
  const char* path;
  Presence presence;
  int max_count;      // checked while reading, before anything is allocated
  const char* items;  // what an element is called in messages
};
struct DerivedKey {  // written for readers; read back, it must equal what the config implies
  const char* path;
  const char* formula;  // for messages
};

// An hourglass level's keys. Their ranges depend on the level's position: cross-field rules.
template <class Level, class Visit>
  requires std::is_same_v<std::remove_const_t<Level>, HourglassLevel>
void visit_fields(Level& lv, Visit& visit) {
  visit(IntKey{"n_pre", required}, lv.n_pre);
  visit(IntKey{"n_post", required}, lv.n_post);
  visit(IntKey{"shorten", required}, lv.shorten);
}

// encoder.input_features as the fields imply it. Every visitor sees it, the reader too, before any
// range is checked: computed in 64 bits, so that wild values read from a file cannot overflow
// (-1, never valid, when it does not fit; the range checks then refuse the field itself).
inline int implied_input_features(const EncoderConfig& e) {
  const int64_t v = 3 + 6 * static_cast<int64_t>(e.n_freqs) + e.point_feats;
  return v >= 0 && v <= INT32_MAX ? static_cast<int>(v) : -1;
}

// Every key of the "config" object, in the order a reader checks them (the first error wins).
template <class Config, class Visit>
  requires std::is_same_v<std::remove_const_t<Config>, ModelConfig>
void visit_fields(Config& c, Visit& visit) {
  visit(TextKey{"architecture", required, {"meshmosaic-hourglass"}}, c.architecture);

  auto& d = c.decoder;
  visit(IntKey{"decoder.n_embd", required, 2, kMaxWidth}, d.n_embd);
  visit(IntKey{"decoder.n_head", required, 1, kMaxHeads}, d.n_head);
  visit(IntKey{"decoder.head_size", required, 2, kMaxWidth}, d.head_size);
  visit(IntKey{"decoder.intermediate_size", required, 1, kMaxIntermediate}, d.intermediate_size);
  visit(IntKey{"decoder.vocab_size", required, 3, kMaxVocab}, d.vocab_size);
  visit(ListKey{"decoder.levels", required, kMaxLevels, "levels"}, d.levels);
  visit(FloatKey{"decoder.rope_base", required, 1e30f}, d.rope_base);
  visit(BoolKey{"decoder.rope_bf16", required}, d.rope_bf16);
  visit(FloatKey{"decoder.norm_eps", required, 1.0f}, d.norm_eps);
  visit(IntKey{"decoder.window", required, 1, kMaxWindow}, d.window);
  visit(IntKey{"decoder.slide", required}, d.slide);  // [1, window]

  auto& e = c.encoder;
  visit(IntKey{"encoder.width", required, 1, kMaxWidth}, e.width);
  visit(IntKey{"encoder.n_head", required, 1, kMaxHeads}, e.n_head);
  visit(IntKey{"encoder.n_latents", required, 1, kMaxLatents}, e.n_latents);
  visit(IntKey{"encoder.n_layers", required, 0, kMaxBlocksPerStack}, e.n_layers);
  visit(IntKey{"encoder.n_freqs", required, 0, kMaxFreqs}, e.n_freqs);
  visit(BoolKey{"encoder.include_pi", required}, e.include_pi);
  visit(IntKey{"encoder.point_feats", required, 0, kMaxPointFeats}, e.point_feats);
  visit(DerivedKey{"encoder.input_features", "3 + 6*n_freqs + point_feats"}, implied_input_features(e));
  visit(IntKey{"encoder.mlp_ratio", required, 1, kMaxMlpRatio}, e.mlp_ratio);
  visit(FloatKey{"encoder.norm_eps", required, 1.0f}, e.norm_eps);
  visit(IntKey{"encoder.cond_dim", required, 1, kMaxWidth}, e.cond_dim);
  visit(IntKey{"encoder.n_points", required, 1, kMaxPoints}, e.n_points);

  // Optional key by key (and as a whole): a converted DeepMesh checkpoint has none of them.
  auto& x = c.extensions;
  visit(BoolKey{"extensions.global_condition", optional}, x.global_condition);
  visit(BoolKey{"extensions.boundary_gru", optional}, x.boundary_gru);
  visit(IntKey{"extensions.gru_hidden", optional}, x.gru_hidden);  // [boundary_gru ? 1 : 0, kMaxWidth]
  visit(BoolKey{"extensions.boundary_prefix", optional}, x.boundary_prefix);
  visit(IntKey{"extensions.max_boundary_faces", optional, 0, kMaxBoundaryFaces}, x.max_boundary_faces);
  visit(TextKey{"extensions.global_frame", optional, {"shape", "patch"}}, x.global_frame);

  auto& v = c.vocab;
  visit(IntKey{"vocab.n_patch", required, 1, kMaxVocab}, v.n_patch);
  visit(IntKey{"vocab.n_block", required, 1, kMaxVocab}, v.n_block);
  visit(IntKey{"vocab.n_offset", required, 1, kMaxVocab}, v.n_offset);
  visit(IntKey{"vocab.bos", required}, v.bos);  // vocab_size - 2
  visit(IntKey{"vocab.eos", required}, v.eos);  // vocab_size - 1
  visit(IntKey{"vocab.quant_levels", required, 2, kMaxQuantLevels}, v.quant_levels);
  visit(BoolKey{"vocab.decode_swap_xz", optional}, v.decode_swap_xz);
}

// Shortest decimal that reads back as the same float, so 1e-5f is written "1e-05".
inline std::string float_text(float v) {
  char buf[64];
  for (int precision = 6; precision <= 9; ++precision) {
    std::snprintf(buf, sizeof(buf), "%.*g", precision, static_cast<double>(v));
    if (std::strtof(buf, nullptr) == v) break;
  }
  return buf;
}

}  // namespace mm::config_schema
