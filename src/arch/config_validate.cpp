// validate_config: the ranges of the schema's rows, then the rules that relate fields.
#include <cmath>
#include <cstdio>
#include <string>

#include "config_schema.h"
#include "meshmosaic/arch/config.h"
#include "meshmosaic/core/printable.h"

namespace mm {

namespace {

using namespace config_schema;

Status range_error(const std::string& field, long long value, long long lo, long long hi) {
  return model_error("config." + field + ": " + std::to_string(value) + " is outside [" + std::to_string(lo) + ", " +
                     std::to_string(hi) + "]");
}

Status check_range(const std::string& field, long long value, long long lo, long long hi) {
  if (value < lo || value > hi) return range_error(field, value, lo, hi);
  return {};
}

// Checks each row's simple range, in table order; stops at the first error.
class RangeCheck {
 public:
  void operator()(const IntKey& k, int value) {
    if (status_.ok() && k.has_range()) status_ = check_range(k.path, value, k.lo, k.hi);
  }
  void operator()(const FloatKey& k, float value) {
    if (status_.ok() && (!std::isfinite(value) || value <= 0.0f || value > k.max)) {
      status_ = model_error("config." + std::string(k.path) + ": " + float_text(value) + " must be finite, > 0 and <= " +
                            float_text(k.max));
    }
  }
  void operator()(const TextKey& k, const std::string& value) {
    if (!status_.ok()) return;
    std::string allowed;
    for (const char* a : k.one_of) {
      if (value == a) return;
      allowed += (allowed.empty() ? "'" : " or '") + std::string(a) + "'";
    }
    status_ = model_error("config." + std::string(k.path) + ": '" + printable(value) + "' is not " + allowed);
  }
  // Booleans have no range; levels and derived values are cross-field rules.
  void operator()(const BoolKey&, bool) {}
  void operator()(const ListKey&, const std::vector<HourglassLevel>&) {}
  void operator()(const DerivedKey&, int) {}

  const Status& status() const { return status_; }

 private:
  Status status_;
};

// Is n = c^3 for an integer c? Returns c or 0.
int cube_root(int n) {
  for (int c = 1; static_cast<long long>(c) * c * c <= n; ++c) {
    if (c * c * c == n) return c;
  }
  return 0;
}

// The hourglass shape; returns the product of all shorten factors through `total_shorten`.
Status check_levels(const DecoderConfig& d, long long& total_shorten) {
  const int n_levels = static_cast<int>(d.levels.size());
  MM_RETURN_IF_ERROR(check_range("decoder.levels (count)", n_levels, 1, kMaxLevels));
  total_shorten = 1;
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
  return {};
}

Status check_decoder(const DecoderConfig& d) {
  if (d.head_size % 2 != 0) {
    return model_error("config.decoder.head_size: " + std::to_string(d.head_size) + " must be even (RoPE rotates halves)");
  }
  if (static_cast<long long>(d.n_head) * d.head_size != d.n_embd) {
    return model_error("config.decoder.n_embd: " + std::to_string(d.n_embd) + " != n_head " + std::to_string(d.n_head) +
                       " * head_size " + std::to_string(d.head_size));
  }
  long long total_shorten = 1;
  MM_RETURN_IF_ERROR(check_levels(d, total_shorten));
  MM_RETURN_IF_ERROR(check_range("decoder.slide", d.slide, 1, d.window));
  // Window starts must stay multiples of the total shortening so that every level's grouping
  // restarts on a group boundary after a slide.
  if (d.window % total_shorten != 0 || d.slide % total_shorten != 0) {
    return model_error("config.decoder.window/slide: " + std::to_string(d.window) + "/" + std::to_string(d.slide) +
                       " must be multiples of the total shortening factor " + std::to_string(total_shorten));
  }
  return {};
}

Status check_vocab(const VocabConfig& v, int vocab_size) {
  const int cp = cube_root(v.n_patch), cb = cube_root(v.n_block), co = cube_root(v.n_offset);
  if (cp == 0 || cb == 0 || co == 0) return model_error("config.vocab: n_patch, n_block and n_offset must be cubes");
  if (static_cast<long long>(cp) * cb * co != v.quant_levels) {
    return model_error("config.vocab.quant_levels: " + std::to_string(v.quant_levels) + " != " + std::to_string(cp) +
                       " * " + std::to_string(cb) + " * " + std::to_string(co) + " cells per axis");
  }
  const long long expected_vocab = 2LL * v.n_patch + v.n_block + v.n_offset + 2;
  if (expected_vocab != vocab_size) {
    return model_error("config.decoder.vocab_size: " + std::to_string(vocab_size) +
                       " != 2*n_patch + n_block + n_offset + 2 = " + std::to_string(expected_vocab));
  }
  if (v.bos != vocab_size - 2 || v.eos != vocab_size - 1) {
    return model_error("config.vocab.bos/eos: " + std::to_string(v.bos) + "/" + std::to_string(v.eos) + " must be " +
                       std::to_string(vocab_size - 2) + "/" + std::to_string(vocab_size - 1));
  }
  return {};
}

}  // namespace

Status validate_config(const ModelConfig& c) {
  // Ranges first: the rules below divide by and multiply checked values only.
  RangeCheck ranges;
  config_schema::visit_fields(c, ranges);
  MM_RETURN_IF_ERROR(ranges.status());

  MM_RETURN_IF_ERROR(check_decoder(c.decoder));
  const EncoderConfig& e = c.encoder;
  if (e.width % e.n_head != 0) {
    return model_error("config.encoder.width: " + std::to_string(e.width) + " is not a multiple of n_head " +
                       std::to_string(e.n_head));
  }
  const ExtensionsConfig& x = c.extensions;
  MM_RETURN_IF_ERROR(check_range("extensions.gru_hidden", x.gru_hidden, x.boundary_gru ? 1 : 0, kMaxWidth));
  return check_vocab(c.vocab, c.decoder.vocab_size);
}

Result<ValidConfig> ValidConfig::make(ModelConfig config) {
  MM_RETURN_IF_ERROR(validate_config(config));
  return ValidConfig(std::move(config));
}

}  // namespace mm
