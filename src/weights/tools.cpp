#include "meshmosaic/weights/tools.h"

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/weights/writer.h"

namespace mm {

namespace {

using json = nlohmann::json;

std::string human_bytes(uint64_t b) {
  char buf[64];
  if (b < 10 * 1024) {
    std::snprintf(buf, sizeof(buf), "%llu B", static_cast<unsigned long long>(b));
  } else if (b < 10ULL * 1024 * 1024) {
    std::snprintf(buf, sizeof(buf), "%.1f KiB", static_cast<double>(b) / 1024.0);
  } else if (b < 10ULL * 1024 * 1024 * 1024) {
    std::snprintf(buf, sizeof(buf), "%.1f MiB", static_cast<double>(b) / (1024.0 * 1024.0));
  } else {
    std::snprintf(buf, sizeof(buf), "%.2f GiB", static_cast<double>(b) / (1024.0 * 1024.0 * 1024.0));
  }
  return buf;
}

std::string on_off(bool b) { return b ? "on" : "off"; }

int64_t total_parameters(const Weights& w) {
  int64_t n = 0;
  for (const TensorView& t : w.tensors()) n += t.numel();
  return n;
}

}  // namespace

std::string weights_info_text(const Weights& w) {
  const ModelConfig& c = w.config();
  const DecoderConfig& d = c.decoder;
  const EncoderConfig& e = c.encoder;
  const ExtensionsConfig& x = c.extensions;
  std::string s;
  char line[512];
  std::snprintf(line, sizeof(line), "file          %s (%s, format version %u, alignment %u)\n", w.path().c_str(),
                human_bytes(w.file_size()).c_str(), w.version(), w.alignment());
  s += line;
  s += "architecture  " + c.architecture + "\n";
  std::string levels;
  for (size_t i = 0; i < d.levels.size(); ++i) {
    const HourglassLevel& lv = d.levels[i];
    if (i > 0) levels += ", ";
    levels += std::to_string(lv.n_pre);
    if (lv.shorten > 0) {
      levels += '+';
      levels += std::to_string(lv.n_post);
      levels += " /";
      levels += std::to_string(lv.shorten);
    }
  }
  std::snprintf(line, sizeof(line),
                "decoder       n_embd %d = %d heads x %d, mlp %d, vocab %d, levels [%s] (%d blocks), rope base %g%s, eps %g, "
                "window %d / slide %d\n",
                d.n_embd, d.n_head, d.head_size, d.intermediate_size, d.vocab_size, levels.c_str(), c.n_blocks(),
                static_cast<double>(d.rope_base), d.rope_bf16 ? " (bf16 tables)" : "", static_cast<double>(d.norm_eps), d.window,
                d.slide);
  s += line;
  std::snprintf(line, sizeof(line),
                "encoder       width %d, %d heads, %d latents (+1), %d layers, %d freqs%s, input features %d, mlp x%d, eps %g, "
                "cond_dim %d, %d points\n",
                e.width, e.n_head, e.n_latents, e.n_layers, e.n_freqs, e.include_pi ? " (x pi)" : "", e.input_features(), e.mlp_ratio,
                static_cast<double>(e.norm_eps), e.cond_dim, e.n_points);
  s += line;
  std::snprintf(line, sizeof(line),
                "extensions    global_condition %s, boundary_gru %s%s, boundary_prefix %s, max_boundary_faces %d, global_frame %s "
                "(context %d tokens)\n",
                on_off(x.global_condition).c_str(), on_off(x.boundary_gru).c_str(),
                x.boundary_gru ? (" (H " + std::to_string(x.gru_hidden) + ")").c_str() : "", on_off(x.boundary_prefix).c_str(),
                x.max_boundary_faces, x.global_frame.c_str(), c.context_tokens());
  s += line;
  const VocabConfig& v = c.vocab;
  std::snprintf(line, sizeof(line), "vocab         patch %d, block %d, offset %d, bos %d, eos %d, quant levels %d\n", v.n_patch, v.n_block,
                v.n_offset, v.bos, v.eos, v.quant_levels);
  s += line;
  s += "provenance    " + w.provenance_json() + "\n";
  uint64_t data_bytes = 0;
  size_t name_width = 4;
  for (const TensorView& t : w.tensors()) {
    data_bytes += t.n_bytes;
    name_width = std::max(name_width, t.name.size());
  }
  const long long n_params = static_cast<long long>(total_parameters(w));
  std::snprintf(line, sizeof(line), "tensors       %zu, %lld parameters, %s of data\n\n", w.tensors().size(), n_params,
                human_bytes(data_bytes).c_str());
  s += line;
  std::snprintf(line, sizeof(line), "%-*s  %-5s  %-14s  %12s  %12s  %s\n", static_cast<int>(name_width), "name", "dtype", "shape", "bytes",
                "offset", "role");
  s += line;
  for (const TensorView& t : w.tensors()) {
    std::snprintf(line, sizeof(line), "%-*s  %-5s  %-14s  %12llu  %12llu  %s\n", static_cast<int>(name_width), std::string(t.name).c_str(),
                  dtype_name(t.dtype), t.shape_string().c_str(), static_cast<unsigned long long>(t.n_bytes),
                  static_cast<unsigned long long>(t.offset), tensor_role_name(t.role));
    s += line;
  }
  return s;
}

std::string weights_info_json(const Weights& w) {
  json j = json::object();
  j["file"] = w.path();
  j["file_size"] = w.file_size();
  j["version"] = w.version();
  j["alignment"] = w.alignment();
  j["parameters"] = total_parameters(w);
  json config;
  config_to_json(w.config(), config);
  j["config"] = std::move(config);
  j["provenance"] = json::parse(w.provenance_json(), nullptr, false);
  json tensors = json::array();
  for (const TensorView& t : w.tensors()) {
    tensors.push_back({{"name", std::string(t.name)},
                       {"dtype", dtype_name(t.dtype)},
                       {"shape", std::vector<int64_t>(t.shape.begin(), t.shape.end())},
                       {"offset", t.offset},
                       {"size", t.n_bytes},
                       {"role", tensor_role_name(t.role)}});
  }
  j["tensors"] = std::move(tensors);
  return j.dump(1, ' ', /*ensure_ascii=*/false, json::error_handler_t::replace);
}

Status convert_weights(const Weights& w, DType dtype, const std::string& path) {
  auto provenance = nlohmann::json::parse(w.provenance_json(), nullptr, false);
  if (!provenance.is_object()) provenance = nlohmann::json::object();
  provenance["dtype"] = dtype_name(dtype);
  return write_weights(path, w.config(), dtype, provenance.dump(), [&](const TensorSpec& spec, size_t, float* values) {
    // The file was validated against the same config, so every expected tensor is present.
    const TensorView* t = w.find(spec.name);
    dtype_to_f32(t->dtype, t->data, t->numel(), values);
  });
}

std::optional<DType> file_dtype(const Weights& w) {
  for (DType d : {DType::f32, DType::f16, DType::bf16, DType::q8_0}) {
    bool all = true;
    for (const TensorView& t : w.tensors()) all = all && t.dtype == storage_dtype(d, t.shape);
    if (all) return d;
  }
  return std::nullopt;
}

Status dump_weights_f32(const Weights& w, const std::string& path) {
  MM_ASSIGN_OR_RETURN(AtomicFile out, AtomicFile::open(path));
  std::vector<float> values;
  for (const TensorView& t : w.tensors()) {
    values.resize(static_cast<size_t>(t.numel()));
    dtype_to_f32(t.dtype, t.data, t.numel(), values.data());
    MM_RETURN_IF_ERROR(out.write(values.data(), values.size() * sizeof(float)));
  }
  return out.commit();
}

std::vector<TensorValueStats> scan_weight_values(const Weights& w) {
  std::vector<TensorValueStats> out;
  std::vector<float> values;
  for (const TensorView& t : w.tensors()) {
    TensorValueStats st;
    st.name = std::string(t.name);
    values.resize(static_cast<size_t>(t.numel()));
    dtype_to_f32(t.dtype, t.data, t.numel(), values.data());
    for (float v : values) {
      if (std::isnan(v)) {
        ++st.n_nan;
      } else if (std::isinf(v)) {
        ++st.n_inf;
      } else {
        st.max_abs = std::max(st.max_abs, static_cast<double>(std::fabs(v)));
      }
    }
    out.push_back(std::move(st));
  }
  return out;
}

}  // namespace mm
