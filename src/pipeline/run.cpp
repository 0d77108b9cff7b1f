#include "meshmosaic/pipeline/run.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/assemble.h"
#include "meshmosaic/pipeline/boundary.h"
#include "meshmosaic/pipeline/order.h"
#include "meshmosaic/tokenizer/detokenizer.h"
#include "meshmosaic/tokenizer/quantize.h"
#include "meshmosaic/tokenizer/serializer.h"
#include "patch_frame.h"

namespace mm {

namespace {

using patch_frame::derive_seed;
using patch_frame::extract_faces;
using patch_frame::pack_points;
using patch_frame::seed_global_points;
using patch_frame::seed_local_points;
using patch_frame::seed_sampling;
using Clock = std::chrono::steady_clock;

Status validate(const RunOptions& o) {
  if (o.input_path.empty() || (o.write_output && o.output_path.empty()))
    return usage_error("an input and an output path are required");
  if (o.patch_faces < 0) return usage_error("--patch-faces must be at least 1 (or 0: the model's)");
  if (o.up_axis < 0 || o.up_axis > 2) return usage_error("--up must be x, y or z");
  if (!(o.boundary_margin >= 0) || !std::isfinite(o.boundary_margin))
    return usage_error("--boundary-margin must be a non-negative number");
  if (o.max_patch_tokens < 1) return usage_error("--max-patch-tokens must be at least 1");
  if (o.max_faces < 0) return usage_error("--max-faces must be >= 0");
  if (!(o.temperature >= 0) || !std::isfinite(o.temperature)) return usage_error("--temperature must be >= 0");
  if (o.retries < 0) return usage_error("--retries must be >= 0");
  if (o.threads < 0) return usage_error("--threads must be >= 0");
  if (o.oracle && !o.model_path.empty()) return usage_error("--oracle and --model exclude each other");
  if (!o.oracle && o.model_path.empty()) {
    return usage_error(
        "no model given and no built-in demo model found: pass --model FILE.mmw or set MESHMOSAIC_MODEL (convert DeepMesh weights with weights-format/convert_deepmesh.py, or "
        "make a random test model with `meshmosaic-weights random --preset tiny tiny.mmw`), or --oracle for the "
        "self-test");
  }
  if (o.write_output) MM_RETURN_IF_ERROR(check_output_path(o.output_path));
  if (!o.report_path.empty()) {
    std::error_code ec;
    std::filesystem::path dir = std::filesystem::path(o.report_path).parent_path();
    if (dir.empty()) dir = ".";
    if (!std::filesystem::is_directory(dir, ec)) return input_error(o.report_path + ": report directory does not exist");
  }
  if (!o.dump_dir.empty()) {
    std::error_code ec;
    const std::filesystem::path parent = std::filesystem::absolute(o.dump_dir, ec).parent_path();
    if (!std::filesystem::is_directory(parent, ec))
      return input_error(o.dump_dir + ": parent of the dump directory does not exist");
  }
  return {};
}

Rgb patch_color(int32_t patch) {
  const uint64_t h = mix64(static_cast<uint64_t>(patch) + 17);
  // Bright, distinct colours: each channel in [64, 255].
  return {static_cast<uint8_t>(64 + (h & 0xff) % 192), static_cast<uint8_t>(64 + ((h >> 8) & 0xff) % 192),
          static_cast<uint8_t>(64 + ((h >> 16) & 0xff) % 192)};
}

// ---- the stages; each takes what it needs and returns what it makes ----

// The input, cleaned, in the shape frame ([-0.95, 0.95] on its longest side).
struct Shape {
  Mesh mesh;
  SimilarityTransform to_shape;  // input frame -> shape frame
  CleanReport cleaned;           // with the input face of every kept face (labels files count those)
};

Result<std::unique_ptr<PatchGenerator>> open_generator(const RunOptions& o, const GeneratorFactory& make_generator) {
  if (o.oracle) return make_oracle_generator();
  if (!make_generator) return internal_error(o.model_path + ": this build has no model engine");
  return make_generator(o.model_path, EngineOptions{o.threads, o.kv_dtype});
}

Result<Shape> load_shape(const RunOptions& o, RunReport& report) {
  Shape shape;
  MM_ASSIGN_OR_RETURN(shape.mesh, read_mesh(o.input_path));
  report.input_vertices = shape.mesh.n_vertices();
  report.input_faces = shape.mesh.n_faces();
  shape.cleaned = clean_mesh(shape.mesh);
  if (shape.mesh.faces.empty()) return input_error(o.input_path + ": no faces left after removing degenerate faces");
  shape.to_shape = normalization_transform(bounding_box(shape.mesh), 0.95);
  apply_transform(shape.mesh, shape.to_shape);
  return shape;
}

Result<Segmentation> segment_shape(const RunOptions& o, const Shape& shape, const SegmentOptions& segment_options) {
  MM_ASSIGN_OR_RETURN(Segmentation segmentation, segment_mesh(shape.mesh, segment_options, shape.cleaned.input_face,
                                                              shape.cleaned.n_input_faces));
  if (!o.dump_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.dump_dir, ec);
    if (ec) return input_error(o.dump_dir + ": cannot create the dump directory: " + ec.message());
    // One label per face of the input file, as `--segment labels:` reads them: a face that cleaning
    // dropped takes the label of the kept face before it (it is dropped again when read back).
    std::vector<int32_t> per_input_face(shape.cleaned.n_input_faces, -1);
    for (size_t f = 0; f < segmentation.labels.size(); ++f) per_input_face[shape.cleaned.input_face[f]] = segmentation.labels[f];
    std::string labels_text;
    int32_t previous = 0;
    for (int32_t& l : per_input_face) {
      if (l < 0) l = previous;
      previous = l;
      labels_text += std::to_string(l) + "\n";
    }
    MM_RETURN_IF_ERROR(write_file_atomically(o.dump_dir + "/labels.txt", labels_text));
  }
  return segmentation;
}

struct Plan {
  std::vector<PatchInfo> patches;
  std::vector<int32_t> order;  // patch ids, BFS from the lowest
};

Plan order_patches(const Mesh& mesh, const Segmentation& segmentation, int up_axis) {
  Plan plan;
  plan.patches = describe_patches(mesh, segmentation.labels, segmentation.n_patches);
  plan.order = bfs_patch_order(plan.patches, up_axis);
  return plan;
}

// What every patch's preparation reads; fixed once the patches are ordered.
struct PatchContext {
  const RunOptions& options;
  const Shape& shape;
  const PatchGenerator& generator;
  SurfaceSamples global_samples;  // whole shape, shape frame; empty unless the model wants it
  BoundaryOptions boundary;
};

Result<PatchContext> make_patch_context(const RunOptions& o, const Shape& shape, const PatchGenerator& generator) {
  PatchContext context{o, shape, generator, {}, {}};
  if (generator.points_per_cloud() > 0 && generator.wants_global_points()) {
    MM_ASSIGN_OR_RETURN(context.global_samples, sample_surface(shape.mesh, generator.points_per_cloud(),
                                                               derive_seed(o.seed, seed_global_points, 0)));
  }
  context.boundary.max_faces = generator.max_boundary_faces();
  context.boundary.margin = o.boundary_margin * bounding_box(shape.mesh).diagonal();
  return context;
}

struct PreparedPatch {
  patch_frame::PatchFrame frame;
  Vec3 displacement = Vec3::Zero();  // glue translation, shape frame
  PatchRequest request;              // everything but the seed and patch_local (set where p rests)
};

// Boundary from the assembled faces near the patch, local frame, point clouds.
Result<PreparedPatch> prepare_patch(const PatchContext& c, const Assembler& assembler, const PatchInfo& patch,
                                    int32_t id) {
  PreparedPatch p;
  p.frame = patch_frame::prepare_patch_frame(assembler, c.shape.mesh, patch.faces, c.boundary);
  p.displacement = patch_frame::glue_displacement(p.frame);
  PatchRequest& request = p.request;
  request.sampling.sampler.temperature = c.options.temperature;
  request.sampling.grammar = c.options.grammar;
  request.sampling.max_new_tokens = c.options.max_patch_tokens;
  if (const std::atomic<bool>* interrupt = c.options.interrupt)
    request.sampling.on_token = [interrupt](int32_t, int64_t) { return !interrupt->load(); };
  request.boundary_tokens = p.frame.boundary_tokens;
  if (const int n_points = c.generator.points_per_cloud(); n_points > 0) {
    MM_ASSIGN_OR_RETURN(const SurfaceSamples local, sample_surface(c.shape.mesh, n_points,
                                                                   derive_seed(c.options.seed, seed_local_points, id),
                                                                   &patch.faces));
    request.local_points = pack_points(local, p.frame.to_local);
    if (c.generator.wants_global_points())
      request.global_points = pack_points(
          c.global_samples, c.generator.global_points_in_patch_frame() ? p.frame.to_local : SimilarityTransform{});
  }
  return p;
}

struct GeneratedPatch {
  Mesh mesh;  // decoded faces, shape frame, before the glue translation
  PatchResult result;
  int attempts = 0;
};

// Generates and decodes, resampling a patch that decodes to nothing.
Result<GeneratedPatch> generate_patch_mesh(PatchGenerator& generator, PreparedPatch& p, const RunOptions& o,
                                           int32_t id) {
  GeneratedPatch g;
  p.request.patch_local = &p.frame.patch_local;
  PostprocessedMesh decoded;
  for (int attempt = 0; attempt <= o.retries; ++attempt) {
    g.attempts = attempt + 1;
    p.request.sampling.sampler.seed = derive_seed(o.seed, seed_sampling, id, attempt);
    MM_ASSIGN_OR_RETURN(g.result, generator.generate(p.request));
    if (g.result.stop == StopReason::interrupted) return Status(ErrorCode::interrupted, "interrupted");
    decoded = patch_frame::decode_patch_tokens(g.result.tokens, g.result.stop == StopReason::eos,
                                               generator.decode_swaps_xz());
    if (!decoded.mesh.faces.empty()) break;
    g.result.stop = StopReason::decode_failure;
  }
  g.mesh = std::move(decoded.mesh);
  for (Vec3& v : g.mesh.vertices) v = p.frame.to_local.invert(v);
  return g;
}

// Glues the patch into the assembly; with --dump-patches also writes its input and output.
Status assemble_generated(Assembler& assembler, const GeneratedPatch& g, const PreparedPatch& p, const PatchInfo& patch,
                          int32_t id, const Shape& shape, const RunOptions& o, PatchReport& pr) {
  const AssembleReport added = patch_frame::assemble_patch(assembler, g.mesh, patch, id, p.frame.to_local, p.displacement);
  pr.output_faces = added.added_faces;
  pr.merged_vertices = added.merged_vertices;
  pr.duplicate_faces = added.duplicate_faces;
  pr.split_faces = added.split_faces;
  if (o.dump_dir.empty()) return {};
  Mesh input_part = extract_faces(shape.mesh, patch.faces);
  invert_transform(input_part, shape.to_shape);
  char name[64];
  std::snprintf(name, sizeof(name), "/patch_%04d_input.ply", id);
  MM_RETURN_IF_ERROR(write_mesh(o.dump_dir + name, input_part));
  if (g.mesh.faces.empty()) return {};
  Mesh generated = g.mesh;
  invert_transform(generated, shape.to_shape);
  std::snprintf(name, sizeof(name), "/patch_%04d_generated.ply", id);
  return write_mesh(o.dump_dir + name, generated);
}

PatchReport describe_patch(int32_t id, const PatchInfo& patch, const PreparedPatch& p, const GeneratedPatch& g,
                           const Shape& shape) {
  PatchReport pr;
  pr.id = id;
  pr.input_faces = patch.faces.size();
  pr.boundary_faces = p.frame.boundary.size();
  pr.attempts = g.attempts;
  pr.seconds = g.result.seconds();
  pr.prompt_tokens = static_cast<int>(g.result.prompt_tokens);
  pr.generated_tokens = g.result.tokens.size();
  pr.tokens_per_second = pr.seconds > 0 ? pr.generated_tokens / pr.seconds : 0.0;
  pr.stop_reason = stop_reason_name(g.result.stop);
  for (int a = 0; a < 3; ++a) pr.displacement[a] = p.displacement[a] / shape.to_shape.scale;
  return pr;
}

// Clean-up, orientation, back to the input frame, patch colours, edge counts.
Result<Mesh> finish_mesh(const Assembler& assembler, const Shape& shape, const RunOptions& o, RunReport& report) {
  Mesh out = assembler.mesh();  // assembly dropped faces with a repeated corner and repeated faces
  const std::vector<int32_t>& face_patch = assembler.face_patch();
  if (out.faces.empty()) return model_error(o.input_path + ": no patch produced any face; nothing to write");
  fix_orientation(out);
  invert_transform(out, shape.to_shape);
  if (o.color_patches) {
    out.face_colors.resize(out.faces.size());
    for (size_t f = 0; f < out.faces.size(); ++f) out.face_colors[f] = patch_color(face_patch[f]);
  }
  const EdgeStats edges = edge_stats(out);
  report.boundary_edges = edges.boundary_edges;
  report.non_manifold_edges = edges.non_manifold_edges;
  report.output_vertices = out.n_vertices();
  report.output_faces = out.n_faces();
  return out;
}

// Wall time per stage, and the progress events.
class StageTimer {
 public:
  StageTimer(const RunOptions& o, RunReport& report) : options_(o), report_(report) {}

  // Ends the stage running since the last call: its time is added to `seconds`.
  void end(RunStage stage, double& seconds) {
    step(seconds);
    notify(stage, nullptr);
  }
  // Adds the time since the last call to `seconds`, without an event (steps of a patch).
  void step(double& seconds) { seconds += lap_seconds(); }
  void patch_done(const PatchReport& patch) { notify(RunStage::patches, &patch); }
  void set_patches_total(size_t n) { patches_total_ = n; }
  double elapsed() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }

 private:
  double lap_seconds() {
    const auto now = Clock::now();
    const double lap = std::chrono::duration<double>(now - last_).count();
    last_ = now;
    return lap;
  }
  void notify(RunStage stage, const PatchReport* patch) {
    if (!options_.progress) return;
    options_.progress(RunProgress{stage, elapsed(), patches_total_, patch, &report_});
    last_ = Clock::now();  // the callback's own time belongs to no stage
  }

  const RunOptions& options_;
  RunReport& report_;
  const Clock::time_point start_ = Clock::now();
  Clock::time_point last_ = start_;
  size_t patches_total_ = 0;
};

}  // namespace

const char* run_stage_name(RunStage stage) {
  switch (stage) {
    case RunStage::load: return "load";
    case RunStage::segment: return "segment";
    case RunStage::order: return "order";
    case RunStage::patches: return "patches";
    case RunStage::finish: return "finish";
    case RunStage::write: return "write";
  }
  return "unknown";
}

nlohmann::json RunReport::to_json() const {
  nlohmann::json j;
  j["generator"] = generator;
  j["input"] = {{"vertices", input_vertices}, {"faces", input_faces}};
  j["output"] = {{"vertices", output_vertices}, {"faces", output_faces}, {"boundary_edges", boundary_edges},
                 {"non_manifold_edges", non_manifold_edges}};
  j["patches_total"] = patches_total;
  j["patches_generated"] = patches_generated;
  j["stopped_at_max_faces"] = stopped_at_max_faces;
  j["seconds"] = {{"load", load_seconds},         {"segment", segment_seconds},   {"order", order_seconds},
                  {"prepare", prepare_seconds},   {"generate", generate_seconds}, {"assemble", assemble_seconds},
                  {"finish", finish_seconds},     {"write", write_seconds},       {"total", total_seconds}};
  nlohmann::json list = nlohmann::json::array();
  for (const PatchReport& p : patches) {
    list.push_back({{"id", p.id},
                    {"input_faces", p.input_faces},
                    {"boundary_faces", p.boundary_faces},
                    {"prompt_tokens", p.prompt_tokens},
                    {"generated_tokens", p.generated_tokens},
                    {"output_faces", p.output_faces},
                    {"stop_reason", p.stop_reason},
                    {"attempts", p.attempts},
                    {"displacement", {p.displacement[0], p.displacement[1], p.displacement[2]}},
                    {"merged_vertices", p.merged_vertices},
                    {"duplicate_faces", p.duplicate_faces},
                    {"non_manifold_split_faces", p.split_faces},
                    {"seconds", p.seconds},
                    {"tokens_per_second", p.tokens_per_second}});
  }
  j["generated_tokens"] = generated_tokens;
  j["patches"] = std::move(list);
  return j;
}

Result<RunReport> run_meshmosaic(const RunOptions& o, const GeneratorFactory& make_generator) {
  RunReport report;
  StageTimer timer(o, report);
  const auto interrupted = [&o] { return o.interrupt && o.interrupt->load(); };
  MM_RETURN_IF_ERROR(validate(o));
  MM_ASSIGN_OR_RETURN(SegmentOptions segment_options, parse_segment_mode(o.segment));
  segment_options.seed = o.seed;
  segment_options.up_axis = o.up_axis;
  if (o.threads > 0) omp_set_num_threads(o.threads);

  MM_ASSIGN_OR_RETURN(const Shape shape, load_shape(o, report));
  MM_ASSIGN_OR_RETURN(const std::unique_ptr<PatchGenerator> generator, open_generator(o, make_generator));
  report.generator = generator->description();
  segment_options.patch_faces = o.patch_faces > 0 ? o.patch_faces : generator->patch_faces();
  timer.end(RunStage::load, report.load_seconds);

  MM_ASSIGN_OR_RETURN(const Segmentation segmentation, segment_shape(o, shape, segment_options));
  timer.end(RunStage::segment, report.segment_seconds);

  const Plan plan = order_patches(shape.mesh, segmentation, o.up_axis);
  report.patches_total = plan.patches.size();
  timer.set_patches_total(plan.patches.size());
  MM_ASSIGN_OR_RETURN(const PatchContext context, make_patch_context(o, shape, *generator));
  timer.end(RunStage::order, report.order_seconds);

  Assembler assembler(patch_frame::boundary_index_cell(shape.mesh, segment_options.patch_faces));
  for (const int32_t id : plan.order) {
    if (interrupted()) return Status(ErrorCode::interrupted, "interrupted");
    if (o.max_faces > 0 && assembler.n_faces() >= static_cast<size_t>(o.max_faces)) {
      report.stopped_at_max_faces = true;
      break;
    }
    const PatchInfo& patch = plan.patches[id];
    MM_ASSIGN_OR_RETURN(PreparedPatch prepared, prepare_patch(context, assembler, patch, id));
    timer.step(report.prepare_seconds);
    MM_ASSIGN_OR_RETURN(const GeneratedPatch generated, generate_patch_mesh(*generator, prepared, o, id));
    timer.step(report.generate_seconds);
    PatchReport& pr = report.patches.emplace_back(describe_patch(id, patch, prepared, generated, shape));
    MM_RETURN_IF_ERROR(assemble_generated(assembler, generated, prepared, patch, id, shape, o, pr));
    report.generated_tokens += pr.generated_tokens;
    ++report.patches_generated;
    timer.step(report.assemble_seconds);
    timer.patch_done(pr);
  }
  timer.end(RunStage::patches, report.assemble_seconds);

  MM_ASSIGN_OR_RETURN(const Mesh out, finish_mesh(assembler, shape, o, report));
  timer.end(RunStage::finish, report.finish_seconds);
  if (interrupted()) return Status(ErrorCode::interrupted, "interrupted");

  if (o.write_output) {
    MM_RETURN_IF_ERROR(write_mesh(o.output_path, out));
    timer.end(RunStage::write, report.write_seconds);
  }
  report.total_seconds = timer.elapsed();
  if (!o.report_path.empty()) MM_RETURN_IF_ERROR(write_file_atomically(o.report_path, report.to_json().dump(2) + "\n"));
  return report;
}

}  // namespace mm
