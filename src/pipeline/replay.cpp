#include "meshmosaic/pipeline/replay.h"

#include <omp.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>

#include <nlohmann/json.hpp>

#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/core/process.h"
#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/model/patch_engine.h"
#include "meshmosaic/model/sampler.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/pipeline/model_generator.h"
#include "meshmosaic/pipeline/segment.h"

namespace mm {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }


class ReplayGenerator final : public PatchGenerator {
 public:
  ReplayGenerator(std::string path, LoadedModel loaded, int threads, DType kv_dtype, std::shared_ptr<ReplayLog> log)
      : path_(std::move(path)), loaded_(std::move(loaded)), threads_(threads), kv_dtype_(kv_dtype), log_(std::move(log)),
        oracle_(make_oracle_generator()) {}

  Result<std::vector<std::vector<PatchResult>>> generate(std::span<const PatchRequest> requests,
                                                         int max_sequences) override {
    const Model& model = loaded_.model;
    const int32_t eos = model.config().vocab.eos;
    std::vector<ReplayPatch> records(requests.size());
    // The tokens a perfect model would draw, EOS included when it would draw it.
    std::vector<std::vector<int32_t>> forced(requests.size());
    for (size_t r = 0; r < requests.size(); ++r) {
      const auto start = Clock::now();
      PatchRequest alone;
      alone.patch_local = requests[r].patch_local;
      alone.boundary_tokens = requests[r].boundary_tokens;
      alone.sampling.max_new_tokens = requests[r].sampling.max_new_tokens;
      MM_ASSIGN_OR_RETURN(std::vector<std::vector<PatchResult>> oracle,
                          oracle_->generate(std::span<const PatchRequest>(&alone, 1), 1));
      forced[r] = std::move(oracle[0][0].tokens);
      if (oracle[0][0].stop == StopReason::eos) forced[r].push_back(eos);
      records[r].oracle_seconds = seconds_since(start);
    }
    // The model's work on them, as the engine's generation loop does it (a replay never retries).
    std::vector<PatchJob> jobs;
    for (size_t r = 0; r < requests.size(); ++r) {
      PatchJob job = requests[r].job();
      job.max_attempts = 1;  // accept still decodes each candidate, as the pipeline needs
      job.sampling = [base = job.sampling, &tokens = forced[r]](int candidate, int attempt) {
        PatchSampling s = base(candidate, attempt);
        s.forced = tokens;
        return s;
      };
      jobs.push_back(std::move(job));
    }
    auto out = generate_patches(model, jobs, max_sequences, threads_, kv_dtype_);
    if (!out.ok()) return Status(out.status().code(), path_ + ": " + out.status().message());
    for (size_t r = 0; r < requests.size(); ++r) {
      ReplayPatch& record = records[r];
      for (const PatchResult& candidate : (*out)[r]) {
        record.encoder_seconds = candidate.encode_seconds;
        record.prefill_seconds += candidate.prefill_seconds;
        record.decode_seconds += candidate.decode_seconds - candidate.prefill_seconds;
        record.prompt_tokens += candidate.prompt_tokens;
        const int64_t n = static_cast<int64_t>(candidate.tokens.size());
        record.generated_tokens += n;
        // EOS: every token is stepped, then EOS drawn; the budget: the last token is not stepped.
        record.decode_steps += candidate.stop == StopReason::eos ? n : std::max<int64_t>(n - 1, 0);
        ++record.candidates;
      }
      log_->patches.push_back(record);
    }
    return out;
  }

  int points_per_cloud() const override { return config().encoder.n_points; }
  bool wants_global_points() const override { return config().extensions.global_condition; }
  bool global_points_in_patch_frame() const override { return config().extensions.global_frame == "patch"; }
  bool decode_swaps_xz() const override { return false; }  // the oracle's tokens are the tokenizer's
  int max_boundary_faces() const override { return config().extensions.max_boundary_faces; }
  int patch_faces() const override { return patch_faces_for_window(config().decoder.window); }
  uint64_t sequence_bytes(int64_t max_tokens) const override {
    return session_bytes(loaded_.model, kv_dtype_, max_tokens);
  }
  uint64_t condition_bytes() const override { return condition_kv_bytes(loaded_.model, config().context_tokens()); }
  std::string description() const override {
    return "replay: " + model_description(path_, config()) + " on the oracle's tokens";
  }

 private:
  const ModelConfig& config() const { return loaded_.model.config(); }
  Status with_path(const Status& s) const { return s.ok() ? s : Status(s.code(), path_ + ": " + s.message()); }

  std::string path_;
  LoadedModel loaded_;
  int threads_;
  DType kv_dtype_;
  std::shared_ptr<ReplayLog> log_;
  std::unique_ptr<PatchGenerator> oracle_;
};

std::vector<DTypeCount> count_dtypes(const Weights& file) {
  std::map<DType, DTypeCount> by_dtype;
  for (const TensorView& t : file.tensors()) {
    DTypeCount& c = by_dtype[t.dtype];
    c.dtype = dtype_name(t.dtype);
    ++c.tensors;
    c.bytes += t.n_bytes;
  }
  std::vector<DTypeCount> out;
  for (auto& [dtype, count] : by_dtype) out.push_back(count);
  return out;
}

std::string mib(double bytes) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f MiB", bytes / 1048576.0);
  return buf;
}

}  // namespace

GeneratorFactory replay_generator_factory(std::shared_ptr<ReplayLog> log) {
  return [log](const std::string& model_path, const EngineOptions& engine) -> Result<std::unique_ptr<PatchGenerator>> {
    const auto start = Clock::now();
    MM_ASSIGN_OR_RETURN(LoadedModel loaded, load_pipeline_model(model_path, engine.kv_dtype));
    log->model_load_seconds = seconds_since(start);
    const ModelConfig& config = loaded.model.config();
    log->parameters = parameter_count(config);
    log->model_file_bytes = loaded.file.file_size();
    log->dtypes = count_dtypes(loaded.file);
    log->patch_faces = patch_faces_for_window(config.decoder.window);
    log->threads = engine.threads > 0 ? engine.threads : omp_get_max_threads();
    log->kv_dtype = dtype_name(engine.kv_dtype);
    return std::unique_ptr<PatchGenerator>(
        new ReplayGenerator(model_path, std::move(loaded), log->threads, engine.kv_dtype, log));
  };
}

Result<ReplayReport> run_replay(const ReplayOptions& o) {
  if (o.model_path.empty()) return usage_error("a replay needs a model (--model FILE.mmw)");
  if (!o.json_path.empty()) {
    std::error_code ec;
    std::filesystem::path dir = std::filesystem::path(o.json_path).parent_path();
    if (dir.empty()) dir = ".";
    if (!std::filesystem::is_directory(dir, ec)) return input_error(o.json_path + ": directory does not exist");
  }
  RunOptions run;
  run.input_path = o.input_path;
  run.output_path = o.output_path;
  run.write_output = !o.output_path.empty();
  run.model_path = o.model_path;
  run.segment = o.segment;
  run.patch_faces = o.patch_faces;
  run.up_axis = o.up_axis;
  run.boundary_margin = o.boundary_margin;
  run.max_patch_tokens = o.max_patch_tokens;
  run.seed = o.seed;
  run.temperature = o.temperature;
  run.retries = 0;
  run.candidates = o.candidates;
  run.parallel_patches = o.parallel_patches;
  run.threads = o.threads;
  run.kv_dtype = o.kv_dtype;
  run.progress = o.progress;

  ReplayReport r;
  r.input_path = o.input_path;
  r.model_path = o.model_path;
  r.load_average_start = load_average();
  auto log = std::make_shared<ReplayLog>();
  const auto start = Clock::now();
  const double cpu_start = process_cpu_seconds();
  auto ran = run_meshmosaic(run, replay_generator_factory(log));
  if (!ran.ok()) {
    // Errors of the per-patch work (the tokenizer's) name no file: they are about the input.
    const Status& s = ran.status();
    const auto names = [&s](const std::string& path) { return !path.empty() && s.message().rfind(path + ":", 0) == 0; };
    if (s.code() == ErrorCode::bad_input && !names(o.input_path) && !names(o.model_path) && !names(o.output_path))
      return Status(s.code(), o.input_path + ": " + s.message());
    return s;
  }
  r.run = std::move(*ran);
  r.total_seconds = seconds_since(start);
  const double cpu = process_cpu_seconds() - cpu_start;
  r.load_average_end = load_average();

  if (log->patches.size() != r.run.patches.size()) {
    return internal_error(o.input_path + ": " + std::to_string(log->patches.size()) + " generate calls for " +
                          std::to_string(r.run.patches.size()) + " patches");
  }
  r.patches = log->patches;
  for (size_t i = 0; i < r.patches.size(); ++i) r.patches[i].id = r.run.patches[i].id;
  r.isa = kernels::isa_name(kernels::active_isa());
  r.threads = log->threads;
  r.kv_dtype = log->kv_dtype;
  r.cpu_share = r.total_seconds > 0 ? cpu / (r.total_seconds * r.threads) : 0.0;
  r.patch_faces = o.patch_faces > 0 ? o.patch_faces : log->patch_faces;
  r.parameters = log->parameters;
  r.model_file_bytes = log->model_file_bytes;
  r.dtypes = log->dtypes;
  r.peak_rss_bytes = peak_rss_bytes();

  const RunReport& run_report = r.run;
  r.load_seconds = run_report.load_seconds;
  r.model_load_seconds = log->model_load_seconds;
  r.segment_seconds = run_report.segment_seconds + run_report.order_seconds;
  r.prepare_seconds = run_report.prepare_seconds;
  for (const ReplayPatch& p : r.patches) {
    r.encoder_seconds += p.encoder_seconds;
    r.prefill_seconds += p.prefill_seconds;
    r.decode_seconds += p.decode_seconds;
    r.oracle_seconds += p.oracle_seconds;
    r.prompt_tokens += p.prompt_tokens;
    r.generated_tokens += p.generated_tokens;
    r.decode_steps += p.decode_steps;
  }
  r.generate_other_seconds =
      run_report.generate_seconds - (r.encoder_seconds + r.prefill_seconds + r.decode_seconds + r.oracle_seconds);
  r.assemble_seconds = run_report.assemble_seconds + run_report.finish_seconds;
  r.write_seconds = run_report.write_seconds;
  r.other_seconds = r.total_seconds - (r.load_seconds + r.segment_seconds + r.prepare_seconds +
                                       run_report.generate_seconds + r.assemble_seconds + r.write_seconds);
  if (!o.json_path.empty()) MM_RETURN_IF_ERROR(write_file_atomically(o.json_path, r.to_json() + "\n"));
  return r;
}

double ReplayReport::faces_per_minute() const {
  return total_seconds > 0 ? double(run.output_faces) / (total_seconds / 60.0) : 0.0;
}

double ReplayReport::decode_tokens_per_second() const {
  return decode_seconds > 0 ? double(generated_tokens) / decode_seconds : 0.0;
}

double ReplayReport::prefill_tokens_per_second() const {
  return prefill_seconds > 0 ? double(prompt_tokens) / prefill_seconds : 0.0;
}

std::string ReplayReport::to_json() const {
  nlohmann::json dtype_json = nlohmann::json::object();
  for (const DTypeCount& d : dtypes) dtype_json[d.dtype] = {{"tensors", d.tensors}, {"bytes", d.bytes}};
  nlohmann::json per_patch = nlohmann::json::array();
  for (size_t i = 0; i < patches.size(); ++i) {
    const ReplayPatch& p = patches[i];
    const PatchReport& q = run.patches[i];
    per_patch.push_back({{"id", p.id},
                         {"input_faces", q.input_faces},
                         {"boundary_faces", q.boundary_faces},
                         {"prompt_tokens", p.prompt_tokens},
                         {"generated_tokens", p.generated_tokens},
                         {"decode_steps", p.decode_steps},
                         {"output_faces", q.output_faces},
                         {"stop_reason", q.stop_reason},
                         {"seconds",
                          {{"oracle", p.oracle_seconds},
                           {"encoder", p.encoder_seconds},
                           {"prefill", p.prefill_seconds},
                           {"decode", p.decode_seconds}}}});
  }
  const nlohmann::json j = {
      {"input", input_path},
      {"model", model_path},
      {"generator", run.generator},
      {"isa", isa},
      {"kv_dtype", kv_dtype},
      {"threads", threads},
      {"load_average_start", load_average_start},
      {"load_average_end", load_average_end},
      {"cpu_share", cpu_share},
      {"parameters", parameters},
      {"model_file_bytes", model_file_bytes},
      {"dtypes", dtype_json},
      {"input_faces", run.input_faces},
      {"input_vertices", run.input_vertices},
      {"output_faces", run.output_faces},
      {"output_vertices", run.output_vertices},
      {"boundary_edges", run.boundary_edges},
      {"patch_faces", patch_faces},
      {"patches", run.patches_total},
      {"waves", run.waves},
      {"candidates", run.candidates},
      {"parallel_patches", run.parallel_patches},
      {"tokens", {{"prompt", prompt_tokens}, {"generated", generated_tokens}, {"decode_steps", decode_steps}}},
      {"model_load_seconds", model_load_seconds},
      {"seconds",
       {{"load", load_seconds},
        {"segment", segment_seconds},
        {"prepare", prepare_seconds},
        {"encoder", encoder_seconds},
        {"prefill", prefill_seconds},
        {"decode", decode_seconds},
        {"oracle", oracle_seconds},
        {"generate_other", generate_other_seconds},
        {"assemble", assemble_seconds},
        {"write", write_seconds},
        {"other", other_seconds},
        {"total", total_seconds}}},
      {"faces_per_minute", faces_per_minute()},
      {"decode_tokens_per_second", decode_tokens_per_second()},
      {"prefill_tokens_per_second", prefill_tokens_per_second()},
      {"peak_rss_bytes", peak_rss_bytes},
      {"per_patch", per_patch}};
  return j.dump();
}

std::string ReplayReport::to_table() const {
  std::string out;
  char buf[1024];
  auto line = [&](const char* fmt, auto... args) {
    std::snprintf(buf, sizeof(buf), fmt, args...);
    out += buf;
  };
  std::string dtype_text;
  for (const DTypeCount& d : dtypes) {
    dtype_text += (dtype_text.empty() ? "" : ", ") + d.dtype + " " + std::to_string(d.tensors) + " (" +
                  mib(double(d.bytes)) + ")";
  }
  line("replay of %s with %s\n", input_path.c_str(), model_path.c_str());
  line("model: %lld parameters, file %s; tensors: %s; KV cache %s\n", static_cast<long long>(parameters),
       mib(double(model_file_bytes)).c_str(), dtype_text.c_str(), kv_dtype.c_str());
  line("isa %s, threads %d; load average %.2f at start, %.2f at end; CPU share %.2f\n", isa.c_str(), threads,
       load_average_start, load_average_end, cpu_share);
  line("%zu input faces -> %zu patches (patch faces %d) -> %zu output faces, %zu vertices, %zu boundary edges\n",
       run.input_faces, run.patches_total, patch_faces, run.output_faces, run.output_vertices, run.boundary_edges);
  line("%zu waves; %d candidates per patch, up to %d patches generated together\n", run.waves, run.candidates,
       run.parallel_patches);
  line("tokens: prompt %lld (prefilled: boundary prefix if any + BOS), generated %lld, decoding steps %lld\n",
       static_cast<long long>(prompt_tokens), static_cast<long long>(generated_tokens),
       static_cast<long long>(decode_steps));
  line("\n%-36s %10s %7s\n", "stage", "seconds", "share");
  auto stage = [&](const char* name, double seconds) {
    line("%-36s %10.3f %6.1f%%\n", name, seconds, total_seconds > 0 ? 100.0 * seconds / total_seconds : 0.0);
  };
  stage("load (mesh + model)", load_seconds);
  line("%-36s %10.3f\n", "  of which the model", model_load_seconds);
  stage("segmentation + order", segment_seconds);
  stage("prepare (boundary, frames, clouds)", prepare_seconds);
  stage("encoder (condition)", encoder_seconds);
  stage("prefill", prefill_seconds);
  stage("decoding", decode_seconds);
  stage("oracle tokens (replay only)", oracle_seconds);
  stage("detokenize + rest of generate", generate_other_seconds);
  stage("assembly + clean-up", assemble_seconds);
  stage("write", write_seconds);
  stage("other", other_seconds);
  stage("total", total_seconds);
  line("\n%.0f faces per minute (%.0f without the oracle's tokenizing); decoding %.1f tokens/s, prefill %.1f tokens/s\n",
       faces_per_minute(),
       total_seconds > oracle_seconds ? double(run.output_faces) / ((total_seconds - oracle_seconds) / 60.0) : 0.0,
       decode_tokens_per_second(), prefill_tokens_per_second());
  line("peak RSS %s\n", mib(double(peak_rss_bytes)).c_str());
  return out;
}

}  // namespace mm
