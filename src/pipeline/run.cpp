#include "meshmosaic/pipeline/run.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>

#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/core/printable.h"
#include "meshmosaic/core/process.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/colors.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/point_cloud.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/assemble.h"
#include "meshmosaic/pipeline/boundary.h"
#include "meshmosaic/pipeline/face_graph.h"
#include "meshmosaic/pipeline/order.h"
#include "meshmosaic/pipeline/schedule.h"
#include "meshmosaic/render/render.h"
#include "meshmosaic/tokenizer/detokenizer.h"
#include "meshmosaic/tokenizer/quantize.h"
#include "meshmosaic/tokenizer/serializer.h"
#include "fallback.h"
#include "patch_frame.h"

namespace mm {

namespace {

using patch_frame::derive_seed;
using patch_frame::extract_faces;
using patch_frame::pack_points;
using patch_frame::seed_global_points;
using patch_frame::seed_local_points;
using patch_frame::seed_candidates;
using patch_frame::seed_fit;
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
  if (o.candidates < 1 || o.candidates > kMaxCandidates)
    return usage_error("--candidates must be in [1, " + std::to_string(kMaxCandidates) + "]");
  if (o.parallel_patches < 0 || o.parallel_patches > kMaxParallelPatches)
    return usage_error("--parallel-patches must be in [1, " + std::to_string(kMaxParallelPatches) + "] (or 0: automatic)");
  if (o.candidates * o.parallel_patches > kMaxBatchSequences)
    return usage_error("--candidates times --parallel-patches is " + std::to_string(o.candidates * o.parallel_patches) +
                       " sequences decoding together; at most " + std::to_string(kMaxBatchSequences));
  if (o.keep_colors && o.color_patches) return usage_error("--keep-colors and --color-patches both colour the output: choose one");
  if (o.candidate_temperature && !(*o.candidate_temperature >= 0 && std::isfinite(*o.candidate_temperature)))
    return usage_error("--candidate-temperature must be >= 0");
  if (o.min_fit && !(*o.min_fit >= 0 && *o.min_fit <= 1)) return usage_error("--min-fit must be in [0, 1]");
  if (o.memory_limit_bytes < 0) return usage_error("the memory limit must be >= 0");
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
  if (!o.preview_path.empty()) {
    if (std::filesystem::path(o.preview_path).extension() != ".png")
      return usage_error("--preview: " + printable(o.preview_path) + ": the picture is a PNG, its name must end in .png");
    MM_RETURN_IF_ERROR(check_output_file(o.preview_path));
  }
  if (!o.dump_dir.empty()) {
    std::error_code ec;
    const std::filesystem::path parent = std::filesystem::absolute(o.dump_dir, ec).parent_path();
    if (!std::filesystem::is_directory(parent, ec))
      return input_error(o.dump_dir + ": parent of the dump directory does not exist");
  }
  return {};
}

// ---- the stages; each takes what it needs and returns what it makes ----

// The input, cleaned, in the shape frame ([-0.95, 0.95] on its longest side).
struct Shape {
  Mesh mesh;                     // a point cloud's surface elements (one face per point, mesh/point_cloud.h)
  SimilarityTransform to_shape;  // input frame -> shape frame
  CleanReport cleaned;           // with the input face of every kept face (labels files count those)
  bool closed = false;           // no edge with one face
  std::optional<FaceGraph> point_graph;  // a point cloud's: segmentation and order use it
};

// A point cloud needs this many points at least: normals come from 16 neighbours, and a patch
// from a few dozen points.
constexpr size_t kMinCloudPoints = 64;

// A point cloud becomes surface elements, so that every stage that samples or measures the input
// works on it unchanged; segmentation and ordering follow its neighbour graph.
Result<Shape> load_cloud(const RunOptions& o, RunReport& report) {
  if (o.oracle) return usage_error("--oracle needs an input with faces; " + o.input_path + " is a point cloud");
  if (o.fallback == Fallback::decimate)
    return usage_error("--fallback decimate needs an input with faces; " + o.input_path + " is a point cloud");
  MM_ASSIGN_OR_RETURN(PointCloud cloud, read_point_cloud(o.input_path));
  if (cloud.points.size() < kMinCloudPoints)
    return input_error(o.input_path + ": " + std::to_string(cloud.points.size()) + " points; a point cloud needs " +
                       std::to_string(kMinCloudPoints) + " at least");
  const bool estimated = cloud.normals.empty();
  if (estimated) estimate_normals(cloud);
  report.input_vertices = report.input_points = cloud.points.size();
  report.input_notes.push_back(o.input_path + ": a point cloud of " + std::to_string(cloud.points.size()) + " points" +
                               (estimated ? ", normals estimated" : ""));
  Shape shape;
  shape.mesh = surface_elements(cloud);
  if (o.keep_colors && !cloud.colors.empty())
    for (const Rgb& c : cloud.colors) shape.mesh.vertex_colors.insert(shape.mesh.vertex_colors.end(), 3, c);
  if (o.keep_colors && !has_colors(shape.mesh))
    report.input_notes.push_back(o.input_path + ": has no colours; --keep-colors keeps none");
  shape.cleaned = clean_mesh(shape.mesh);
  shape.to_shape = normalization_transform(bounding_box(shape.mesh), 0.95);
  apply_transform(shape.mesh, shape.to_shape);
  std::vector<Vec3> normals;
  for (int32_t f : shape.cleaned.input_face) normals.push_back(cloud.normals[f]);
  shape.point_graph = build_point_graph(shape.mesh, normals);
  return shape;
}

Result<std::unique_ptr<PatchGenerator>> open_generator(const RunOptions& o, const GeneratorFactory& make_generator) {
  if (o.oracle) return make_oracle_generator();
  if (!make_generator) return internal_error(o.model_path + ": this build has no model engine");
  return make_generator(o.model_path, EngineOptions{o.threads, o.kv_dtype});
}

Result<Shape> load_shape(const RunOptions& o, RunReport& report) {
  Shape shape;
  MM_ASSIGN_OR_RETURN(const bool cloud, is_point_cloud_file(o.input_path));
  if (cloud) return load_cloud(o, report);
  ReadOptions read_options;
  read_options.notes = &report.input_notes;
  MM_ASSIGN_OR_RETURN(shape.mesh, read_mesh(o.input_path, read_options));
  if (o.keep_colors && !has_colors(shape.mesh))
    report.input_notes.push_back(o.input_path + ": has no vertex or face colours; --keep-colors keeps none");
  report.input_vertices = shape.mesh.n_vertices();
  report.input_faces = shape.mesh.n_faces();
  shape.cleaned = clean_mesh(shape.mesh);
  if (shape.mesh.faces.empty()) return input_error(o.input_path + ": no faces left after removing degenerate faces");
  shape.to_shape = normalization_transform(bounding_box(shape.mesh), 0.95);
  apply_transform(shape.mesh, shape.to_shape);
  shape.closed = edge_stats(shape.mesh).boundary_edges == 0;
  return shape;
}

Result<Segmentation> segment_shape(const RunOptions& o, const Shape& shape, const SegmentOptions& segment_options) {
  const FaceGraph* graph = shape.point_graph ? &*shape.point_graph : nullptr;
  MM_ASSIGN_OR_RETURN(Segmentation segmentation, segment_mesh(shape.mesh, segment_options, shape.cleaned.input_face,
                                                              shape.cleaned.n_input_faces, graph));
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
  PatchSchedule schedule;      // parents and waves
};

Plan order_patches(const Shape& shape, const Segmentation& segmentation, int up_axis, double margin) {
  const Mesh& mesh = shape.mesh;
  Plan plan;
  plan.patches = describe_patches(mesh, segmentation.labels, segmentation.n_patches,
                                  shape.point_graph ? &*shape.point_graph : nullptr);
  plan.order = bfs_patch_order(plan.patches, up_axis);
  plan.schedule = schedule_patches(mesh, plan.patches, plan.order, margin);
  return plan;
}

// The number of patches generated together: the options' (an error when the batch does not fit
// in memory), or with --parallel-patches 0 the default, lowered until it fits. Checked before any
// work.
Result<int> patches_at_once(const RunOptions& o, const PatchGenerator& generator) {
  const uint64_t per_sequence = generator.sequence_bytes(int64_t(o.max_patch_tokens) + 1 + 9 * int64_t(generator.max_boundary_faces()));
  const int64_t available = o.memory_limit_bytes > 0 ? o.memory_limit_bytes : available_memory_bytes();
  // A condition is held from a patch's first sequence to its last: at most one more than the
  // patches decoding at once.
  const auto need = [&](int n) { return per_sequence * uint64_t(o.candidates * n) + generator.condition_bytes() * uint64_t(n + 1); };
  const auto fits = [&](int n) { return per_sequence == 0 || available < 0 || need(n) <= uint64_t(available); };
  int n = o.parallel_patches;
  if (n == 0) {
    n = std::min(kDefaultParallelPatches, kMaxBatchSequences / o.candidates);
    while (n > 1 && !fits(n)) --n;
  }
  if (fits(n)) return n;
  char text[320];
  std::snprintf(text, sizeof(text),
                "--parallel-patches %d with --candidates %d needs %.2f GiB (%d decoding sequences of %.2f GiB each and "
                "their conditions); %.2f GiB of memory is available: lower them, or use --kv-type f16",
                n, o.candidates, double(need(n)) / 1073741824.0, o.candidates * n, double(per_sequence) / 1073741824.0,
                double(available) / 1073741824.0);
  return usage_error(text);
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

// Boundary from the assembled faces of the patch's parents, local frame, point clouds.
Result<PreparedPatch> prepare_patch(const PatchContext& c, const Assembler& assembler, const PatchInfo& patch,
                                    int32_t id, const std::vector<int32_t>& parents) {
  PreparedPatch p;
  p.frame = patch_frame::prepare_patch_frame(assembler, c.shape.mesh, patch.faces, c.boundary, parents);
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
  Mesh mesh;  // the chosen candidate's decoded faces, shape frame, before the glue translation
  PatchResult result;  // the chosen candidate's
  std::vector<CandidateReport> candidates;
  size_t chosen = 0;
};

// The sampling of every candidate and attempt: candidate 0 draws the seeds a run with one
// candidate draws, the others streams of their own.
uint64_t candidate_seed(uint64_t seed, int32_t id, int candidate, int attempt) {
  if (candidate == 0) return derive_seed(seed, seed_sampling, id, attempt);
  return derive_seed(mix64(seed + uint64_t(candidate)), seed_candidates, id, attempt);
}

// Greedy candidates would all be the same: after the first, they sample (0.5 when the run is
// greedy, unless the options say otherwise).
float candidate_temperature(const RunOptions& o) {
  if (o.candidate_temperature) return *o.candidate_temperature;
  return o.temperature > 0 ? o.temperature : 0.5f;
}

// What a patch's request keeps of its candidates while they are generated: the faces and the fit
// of each one's last attempt, decoded and scored once (by the retry check).
struct DecodedCandidates {
  std::vector<PostprocessedMesh> decoded;
  std::vector<PatchFit> fit;
};

void set_sampling(PatchRequest& request, const RunOptions& o, const PatchGenerator& generator, int32_t id,
                  const Mesh& patch_local, DecodedCandidates& decoded) {
  request.patch_local = &patch_local;
  request.candidates = o.candidates;
  request.max_attempts = o.retries + 1;
  const float others = candidate_temperature(o);
  request.vary = [seed = o.seed, id, others](int candidate, int attempt, PatchSampling& sampling) {
    sampling.sampler.seed = candidate_seed(seed, id, candidate, attempt);
    if (candidate > 0) sampling.sampler.temperature = others;
  };
  decoded.decoded.assign(size_t(o.candidates), {});
  decoded.fit.assign(size_t(o.candidates), {});
  const bool swap_xz = generator.decode_swaps_xz();
  FitOptions fit_options;
  fit_options.seed = derive_seed(o.seed, seed_fit, id);
  // A candidate that decodes to no face, or with --min-fit fits worse, is resampled.
  request.accept = [&decoded, &patch_local, swap_xz, fit_options, min_fit = o.min_fit](int candidate,
                                                                                      const PatchResult& result) {
    PostprocessedMesh& d = decoded.decoded[size_t(candidate)];
    d = patch_frame::decode_patch_tokens(result.tokens, result.stop == StopReason::eos, swap_xz);
    PatchFit& fit = decoded.fit[size_t(candidate)];
    fit = score_patch_fit(d.mesh, patch_local, fit_options);
    return !d.mesh.faces.empty() && (!min_fit || fit.fit >= *min_fit);
  };
}

// The candidates of a patch: the best fit kept (ties: the first).
GeneratedPatch choose_candidate(std::vector<PatchResult>& results, DecodedCandidates& decoded, const PreparedPatch& p) {
  GeneratedPatch g;
  for (size_t c = 0; c < results.size(); ++c) {
    PatchResult& r = results[c];
    Mesh& mesh = decoded.decoded[c].mesh;
    if (mesh.faces.empty()) r.stop = StopReason::decode_failure;
    CandidateReport& report = g.candidates.emplace_back();
    report.generated_tokens = r.tokens.size();
    report.stop_reason = stop_reason_name(r.stop);
    report.attempts = r.attempts;
    report.faces = mesh.faces.size();
    report.fit = decoded.fit[c];
    if (c > 0 && better_fit(report.fit, g.candidates[g.chosen].fit)) g.chosen = c;
  }
  g.result = std::move(results[g.chosen]);
  g.mesh = std::move(decoded.decoded[g.chosen].mesh);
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

// Whether --fallback decimate has anything to do: a poor patch, or an open or non-manifold edge
// in the output of a closed input.
bool needs_fallback(const Mesh& assembled, const RunReport& report, bool input_closed) {
  if (report.poor_patches > 0) return true;
  const EdgeStats edges = edge_stats(assembled);
  return input_closed && (edges.boundary_edges > 0 || edges.non_manifold_edges > 0);
}

// The patches that fell back and every patch's faces in the output after the fallback pass
// (`fell_back` in the order of report.patches).
void record_fallback(const std::vector<int32_t>& face_patch, const std::vector<uint8_t>& fell_back, RunReport& report) {
  std::vector<size_t> faces(report.patches_total, 0);
  for (int32_t p : face_patch)
    if (p >= 0) ++faces[size_t(p)];
  for (size_t k = 0; k < report.patches.size(); ++k) {
    PatchReport& pr = report.patches[k];
    pr.fell_back = fell_back[k];
    pr.output_faces = faces[size_t(pr.id)];
    report.fallback_patches += pr.fell_back;
  }
}

PatchReport describe_patch(int32_t id, const PatchInfo& patch, const PreparedPatch& p, GeneratedPatch& g,
                           const Shape& shape, const PatchSchedule& schedule, double seconds) {
  PatchReport pr;
  pr.id = id;
  pr.wave = schedule.wave[id];
  pr.parents = schedule.parents[id];
  pr.candidates = std::move(g.candidates);
  pr.chosen = g.chosen;
  pr.input_faces = patch.faces.size();
  pr.boundary_faces = p.frame.boundary.size();
  pr.attempts = g.result.attempts;
  pr.seconds = seconds;
  pr.prompt_tokens = static_cast<int>(g.result.prompt_tokens);
  pr.generated_tokens = g.result.tokens.size();
  size_t all_tokens = 0;  // of every candidate: the work the seconds paid for
  for (const CandidateReport& c : pr.candidates) all_tokens += c.generated_tokens;
  pr.tokens_per_second = pr.seconds > 0 ? double(all_tokens) / pr.seconds : 0.0;
  pr.stop_reason = stop_reason_name(g.result.stop);
  pr.fit = pr.candidates[pr.chosen].fit;
  for (int a = 0; a < 3; ++a) pr.displacement[a] = p.displacement[a] / shape.to_shape.scale;
  return pr;
}

// How the whole output is scored against the input, in the shape frame ([-0.95, 0.95] on the
// longest side): 16 times a patch's samples over a surface some 10 times a patch's, so about
// half the match distance keeps the sampling's own misses as rare (about 1e-5 on a sphere).
FitOptions mesh_fit_options(uint64_t seed) {
  FitOptions options;
  options.samples = 65536;
  options.seed = derive_seed(seed, seed_fit, ~uint64_t(0));
  options.match_distance = 0.025;
  options.border_distance = 0.01;
  return options;
}

// Clean-up, orientation, the fit, back to the input frame, patch colours, edge counts.
Result<Mesh> finish_mesh(Mesh out, const std::vector<int32_t>& face_patch, const Shape& shape, const RunOptions& o,
                         RunReport& report) {
  if (out.faces.empty()) return model_error(o.input_path + ": no patch produced any face; nothing to write");
  fix_orientation(out);
  report.fit = score_patch_fit(out, shape.mesh, mesh_fit_options(o.seed));
  if (o.keep_colors) out.vertex_colors = colors_at_nearest_points(shape.mesh, out.vertices);
  invert_transform(out, shape.to_shape);
  if (o.color_patches) out.face_colors = patch_colors(face_patch);
  const EdgeStats edges = edge_stats(out);
  report.boundary_edges = edges.boundary_edges;
  report.non_manifold_edges = edges.non_manifold_edges;
  report.output_vertices = out.n_vertices();
  report.output_faces = out.n_faces();
  return out;
}

// --preview: the input with its patches | the output with its patches, in the input's frame.
Status write_preview(const std::string& path, const Shape& shape, const Segmentation& segmentation, Mesh out,
                     const std::vector<int32_t>& face_patch) {
  Mesh in = shape.mesh;  // a point cloud's surface elements: each point a small disc
  invert_transform(in, shape.to_shape);
  in.vertex_colors.clear();
  in.face_colors = patch_colors(segmentation.labels);
  out.vertex_colors.clear();
  out.face_colors = patch_colors(face_patch);
  RenderOptions options;
  options.cell_size = kPreviewCellSize;
  options.same_frame = true;
  MM_ASSIGN_OR_RETURN(const Image image, render_meshes({&in, &out}, options));
  return write_png(path, image);
}

nlohmann::json fit_json(const PatchFit& fit) {
  // JSON has no infinity: what cannot be scored (no face) is null.
  const auto number = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  return {{"fit", fit.fit},
          {"f1", fit.f1},
          {"precision", fit.precision},
          {"recall", fit.recall},
          {"score", number(fit.score)},
          {"chamfer", number(fit.chamfer)},
          {"normal_agreement", fit.normal_agreement},
          {"open_edges", fit.open_edges},
          {"open_edges_inside", fit.open_edges_inside}};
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

Result<Fallback> parse_fallback(const std::string& text) {
  if (text == "none") return Fallback::none;
  if (text == "decimate") return Fallback::decimate;
  return usage_error("--fallback must be none or decimate, not '" + printable(text) + "'");
}

size_t RunReport::poor_patches_kept() const {
  size_t kept = 0;
  for (const PatchReport& p : patches) kept += p.poor && !p.fell_back;
  return kept;
}

bool RunReport::poor() const { return fit.fit < min_fit || poor_patches_kept() > 0; }

const char* RunReport::fit_words() const {
  if (poor()) return "poor";
  return fit.fit >= kGoodFit ? "good" : "fair";
}

nlohmann::json RunReport::to_json() const {
  nlohmann::json j;
  j["generator"] = generator;
  j["input"] = {{"vertices", input_vertices}, {"faces", input_faces}, {"points", input_points}, {"notes", input_notes}};
  j["output"] = {{"vertices", output_vertices}, {"faces", output_faces}, {"boundary_edges", boundary_edges},
                 {"non_manifold_edges", non_manifold_edges}};
  j["patches_total"] = patches_total;
  j["patches_generated"] = patches_generated;
  j["stopped_at_max_faces"] = stopped_at_max_faces;
  j["waves"] = waves;
  j["fit"] = fit_json(fit);
  j["fit_words"] = fit_words();
  j["min_fit"] = min_fit;
  j["input_closed"] = input_closed;
  j["poor_patches"] = poor_patches;
  j["fallback_patches"] = fallback_patches;
  j["zipped_seams"] = zipped_seams;
  j["candidates"] = candidates;
  j["parallel_patches"] = parallel_patches;
  j["seconds"] = {{"load", load_seconds},         {"segment", segment_seconds},   {"order", order_seconds},
                  {"prepare", prepare_seconds},   {"generate", generate_seconds}, {"assemble", assemble_seconds},
                  {"finish", finish_seconds},     {"write", write_seconds},       {"total", total_seconds}};
  nlohmann::json list = nlohmann::json::array();
  for (const PatchReport& p : patches) {
    nlohmann::json candidate_list = nlohmann::json::array();
    for (const CandidateReport& c : p.candidates) {
      candidate_list.push_back({{"generated_tokens", c.generated_tokens}, {"stop_reason", c.stop_reason},
                                {"attempts", c.attempts}, {"faces", c.faces}, {"fit", fit_json(c.fit)}});
    }
    list.push_back({{"id", p.id},
                    {"wave", p.wave},
                    {"parents", p.parents},
                    {"candidates", std::move(candidate_list)},
                    {"chosen", p.chosen},
                    {"input_faces", p.input_faces},
                    {"boundary_faces", p.boundary_faces},
                    {"prompt_tokens", p.prompt_tokens},
                    {"generated_tokens", p.generated_tokens},
                    {"output_faces", p.output_faces},
                    {"stop_reason", p.stop_reason},
                    {"attempts", p.attempts},
                    {"fit", fit_json(p.fit)},
                    {"poor", p.poor},
                    {"fell_back", p.fell_back},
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
  report.candidates = o.candidates;
  report.min_fit = o.min_fit.value_or(kDefaultMinFit);
  report.input_closed = shape.closed;
  MM_ASSIGN_OR_RETURN(const int parallel_patches, patches_at_once(o, *generator));
  report.parallel_patches = parallel_patches;
  segment_options.patch_faces = o.patch_faces > 0 ? o.patch_faces : generator->patch_faces();
  timer.end(RunStage::load, report.load_seconds);

  MM_ASSIGN_OR_RETURN(const Segmentation segmentation, segment_shape(o, shape, segment_options));
  timer.end(RunStage::segment, report.segment_seconds);

  MM_ASSIGN_OR_RETURN(const PatchContext context, make_patch_context(o, shape, *generator));
  const Plan plan = order_patches(shape, segmentation, o.up_axis, context.boundary.margin);
  report.patches_total = plan.patches.size();
  report.waves = plan.schedule.waves.size();
  timer.set_patches_total(plan.patches.size());
  timer.end(RunStage::order, report.order_seconds);

  // Waves in order, each in chunks of patches prepared, generated together and assembled in the
  // order's sequence. A patch sees only its parents' faces, all assembled in earlier waves, so
  // neither the chunk nor the number of patches decoding at once changes any result.
  const double index_cell = patch_frame::boundary_index_cell(shape.mesh, segment_options.patch_faces);
  Assembler assembler(index_cell);
  std::vector<fallback::GeneratedPiece> pieces;  // with --fallback decimate
  const size_t chunk_size = 4 * size_t(parallel_patches);
  const auto full = [&] { return o.max_faces > 0 && assembler.n_faces() >= static_cast<size_t>(o.max_faces); };
  for (const std::vector<int32_t>& wave : plan.schedule.waves) {
    for (size_t first = 0; first < wave.size() && !report.stopped_at_max_faces; first += chunk_size) {
      if (interrupted()) return Status(ErrorCode::interrupted, "interrupted");
      if (full()) {
        report.stopped_at_max_faces = true;
        break;
      }
      const std::span<const int32_t> ids(wave.data() + first, std::min(chunk_size, wave.size() - first));
      std::vector<PreparedPatch> prepared;
      prepared.reserve(ids.size());
      std::vector<DecodedCandidates> decoded(ids.size());
      std::vector<PatchRequest> requests;
      requests.reserve(ids.size());
      for (size_t i = 0; i < ids.size(); ++i) {
        const int32_t id = ids[i];
        MM_ASSIGN_OR_RETURN(PreparedPatch p, prepare_patch(context, assembler, plan.patches[id], id, plan.schedule.parents[id]));
        prepared.push_back(std::move(p));
        requests.push_back(std::move(prepared.back().request));
        set_sampling(requests.back(), o, *generator, id, prepared.back().frame.patch_local, decoded[i]);
      }
      timer.step(report.prepare_seconds);
      MM_ASSIGN_OR_RETURN(std::vector<std::vector<PatchResult>> results,
                          generator->generate(requests, parallel_patches * o.candidates));
      for (const std::vector<PatchResult>& candidates : results)
        for (const PatchResult& r : candidates)
          if (r.stop == StopReason::interrupted) return Status(ErrorCode::interrupted, "interrupted");
      timer.step(report.generate_seconds);
      for (size_t i = 0; i < ids.size(); ++i) {
        if (full()) {
          report.stopped_at_max_faces = true;
          break;
        }
        const int32_t id = ids[i];
        const PatchInfo& patch = plan.patches[id];
        double seconds = results[i].empty() ? 0.0 : results[i][0].encode_seconds;
        for (const PatchResult& r : results[i]) seconds += r.decode_seconds;
        GeneratedPatch generated = choose_candidate(results[i], decoded[i], prepared[i]);
        timer.step(report.generate_seconds);
        PatchReport& pr =
            report.patches.emplace_back(describe_patch(id, patch, prepared[i], generated, shape, plan.schedule, seconds));
        pr.poor = !(pr.fit.fit >= report.min_fit);
        report.poor_patches += pr.poor;
        MM_RETURN_IF_ERROR(assemble_generated(assembler, generated, prepared[i], patch, id, shape, o, pr));
        if (o.fallback == Fallback::decimate)
          pieces.push_back({id, std::move(generated.mesh), prepared[i].displacement, prepared[i].frame.to_local, pr.poor});
        for (const CandidateReport& c : pr.candidates) report.generated_tokens += c.generated_tokens;
        ++report.patches_generated;
        timer.step(report.assemble_seconds);
        timer.patch_done(pr);
      }
    }
    if (report.stopped_at_max_faces) break;
  }
  timer.end(RunStage::patches, report.assemble_seconds);

  // Assembly dropped faces with a repeated corner and repeated faces.
  Mesh assembled = assembler.mesh();
  std::vector<int32_t> face_patch = assembler.face_patch();
  // A run stopped at --max-faces is not closed: only its poor patches are replaced.
  const bool closed = shape.closed && !report.stopped_at_max_faces;
  if (o.fallback == Fallback::decimate && needs_fallback(assembled, report, closed)) {
    fallback::FallbackAssembly replaced =
        fallback::assemble_with_fallback(shape.mesh, plan.patches, pieces, index_cell, closed);
    assembled = std::move(replaced.mesh);
    face_patch = std::move(replaced.face_patch);
    report.zipped_seams = replaced.zipped_seams;
    record_fallback(face_patch, replaced.fell_back, report);
  }
  MM_ASSIGN_OR_RETURN(const Mesh out, finish_mesh(std::move(assembled), face_patch, shape, o, report));
  timer.end(RunStage::finish, report.finish_seconds);
  if (interrupted()) return Status(ErrorCode::interrupted, "interrupted");

  if (o.write_output) {
    MM_RETURN_IF_ERROR(write_mesh(o.output_path, out));
    if (!o.preview_path.empty()) MM_RETURN_IF_ERROR(write_preview(o.preview_path, shape, segmentation, out, face_patch));
    timer.end(RunStage::write, report.write_seconds);
  }
  report.total_seconds = timer.elapsed();
  if (!o.report_path.empty()) MM_RETURN_IF_ERROR(write_file_atomically(o.report_path, report.to_json().dump(2) + "\n"));
  return report;
}

}  // namespace mm
