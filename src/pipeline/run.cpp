#include "meshmosaic/pipeline/run.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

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
#include "text_file.h"

namespace mm {

namespace {

using patch_frame::derive_seed;
using patch_frame::extract_faces;
using patch_frame::pack_points;
using patch_frame::seed_global_points;
using patch_frame::seed_local_points;
using patch_frame::seed_sampling;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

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

void print_progress(const RunOptions& o, size_t done, size_t total, const PatchReport& p, double elapsed,
                    size_t tokens_total, double generate_seconds) {
  if (o.quiet) return;
  const double rate = generate_seconds > 0 ? tokens_total / generate_seconds : 0.0;
  const double eta = done > 0 ? elapsed / done * (total - done) : 0.0;
  if (o.progress_tty) {
    std::fprintf(stderr, "\rmeshmosaic: patch %zu/%zu  %zu faces  %.1f tok/s  %.0fs elapsed  ~%.0fs left   ", done, total,
                 p.output_faces, rate, elapsed, eta);
    if (done == total) std::fprintf(stderr, "\n");
  } else {
    std::fprintf(stderr, "meshmosaic: patch %zu/%zu (id %d): %zu input faces, %zu boundary faces, %zu tokens, %zu faces, %s, %.2fs\n",
                 done, total, p.id, p.input_faces, p.boundary_faces, p.generated_tokens, p.output_faces,
                 p.stop_reason.c_str(), p.seconds);
  }
}

}  // namespace

nlohmann::json RunReport::to_json() const {
  nlohmann::json j;
  j["generator"] = generator;
  j["input"] = {{"vertices", input_vertices}, {"faces", input_faces}};
  j["output"] = {{"vertices", output_vertices}, {"faces", output_faces}, {"boundary_edges", boundary_edges},
                 {"non_manifold_edges", non_manifold_edges}};
  j["patches_total"] = patches_total;
  j["patches_generated"] = patches_generated;
  j["stopped_at_max_faces"] = stopped_at_max_faces;
  j["seconds"] = {{"load", load_seconds}, {"segment", segment_seconds}, {"sample", sample_seconds},
                  {"generate", generate_seconds}, {"assemble", assemble_seconds}, {"write", write_seconds},
                  {"total", total_seconds}};
  size_t tokens = 0;
  nlohmann::json list = nlohmann::json::array();
  for (const PatchReport& p : patches) {
    tokens += p.generated_tokens;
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
  j["generated_tokens"] = tokens;
  j["patches"] = std::move(list);
  return j;
}

Result<RunReport> run_meshmosaic(const RunOptions& o, const GeneratorFactory& make_generator) {
  const auto start = Clock::now();
  MM_RETURN_IF_ERROR(validate(o));
  MM_ASSIGN_OR_RETURN(SegmentOptions segment_options, parse_segment_mode(o.segment));
  segment_options.seed = o.seed;
  if (o.threads > 0) omp_set_num_threads(o.threads);
  RunReport report;

  // ---- load ----
  auto stage = Clock::now();
  MM_ASSIGN_OR_RETURN(Mesh mesh, read_mesh(o.input_path));
  std::unique_ptr<PatchGenerator> generator;
  if (o.oracle) {
    generator = make_oracle_generator();
  } else if (!make_generator) {
    return internal_error(o.model_path + ": this build has no model engine");
  } else {
    MM_ASSIGN_OR_RETURN(generator, make_generator(o.model_path, EngineOptions{o.threads, o.kv_dtype}));
  }
  segment_options.patch_faces = o.patch_faces > 0 ? o.patch_faces : generator->patch_faces();
  report.generator = generator->description();
  report.input_vertices = mesh.n_vertices();
  report.input_faces = mesh.n_faces();
  std::vector<int32_t> outside_labels;
  if (segment_options.mode == SegmentMode::labels) {
    MM_ASSIGN_OR_RETURN(outside_labels, read_face_labels(segment_options.labels_path, mesh.n_faces()));
    // Cleaning drops faces: keep the labels of the faces that stay.
    std::vector<int32_t> kept;
    for (size_t f = 0; f < mesh.n_faces(); ++f) {
      const Face& t = mesh.faces[f];
      if (t[0] != t[1] && t[1] != t[2] && t[0] != t[2] && face_cross(mesh, f).squaredNorm() > 0)
        kept.push_back(outside_labels[f]);
    }
    outside_labels = std::move(kept);
  }
  clean_mesh(mesh);
  if (mesh.faces.empty()) return input_error(o.input_path + ": no faces left after removing degenerate faces");
  const SimilarityTransform to_shape = normalization_transform(bounding_box(mesh), 0.95);
  apply_transform(mesh, to_shape);
  report.load_seconds = seconds_since(stage);

  // ---- segment and order ----
  stage = Clock::now();
  Segmentation segmentation;
  if (segment_options.mode == SegmentMode::labels) {
    segmentation.labels = std::move(outside_labels);
    segmentation.n_patches = split_disconnected_labels(mesh, segmentation.labels);
  } else {
    MM_ASSIGN_OR_RETURN(segmentation, segment_mesh(mesh, segment_options));
  }
  const std::vector<PatchInfo> patches = describe_patches(mesh, segmentation.labels, segmentation.n_patches);
  const std::vector<int32_t> order = bfs_patch_order(patches, o.up_axis);
  report.patches_total = patches.size();
  report.segment_seconds = seconds_since(stage);

  if (!o.dump_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.dump_dir, ec);
    if (ec) return input_error(o.dump_dir + ": cannot create the dump directory: " + ec.message());
    std::string labels_text;
    for (int32_t l : segmentation.labels) labels_text += std::to_string(l) + "\n";
    MM_RETURN_IF_ERROR(write_text_atomically(o.dump_dir + "/labels.txt", labels_text));
  }

  // ---- global point cloud (whole shape, shape frame) ----
  stage = Clock::now();
  const int n_points = generator->points_per_cloud();
  SurfaceSamples global_samples;
  if (n_points > 0 && generator->wants_global_points()) {
    MM_ASSIGN_OR_RETURN(global_samples, sample_surface(mesh, n_points, derive_seed(o.seed, seed_global_points, 0)));
  }
  report.sample_seconds += seconds_since(stage);

  const double margin = o.boundary_margin * bounding_box(mesh).diagonal();
  Assembler assembler;
  size_t tokens_total = 0;
  for (size_t step = 0; step < order.size(); ++step) {
    if (o.interrupt && o.interrupt->load()) return Status(ErrorCode::interrupted, "interrupted");
    if (o.max_faces > 0 && assembler.n_faces() >= static_cast<size_t>(o.max_faces)) {
      report.stopped_at_max_faces = true;
      break;
    }
    const int32_t id = order[step];
    const PatchInfo& patch = patches[id];
    PatchReport pr;
    pr.id = id;
    pr.input_faces = patch.faces.size();

    // Boundary: generated faces near this patch, and the local frame around both.
    stage = Clock::now();
    const Mesh assembled = assembler.mesh();
    BoundaryOptions boundary_options;
    boundary_options.max_faces = generator->max_boundary_faces();
    boundary_options.margin = margin;
    const patch_frame::PatchFrame frame = patch_frame::prepare_patch_frame(assembled, mesh, patch.faces, boundary_options);
    pr.boundary_faces = frame.boundary.size();
    const SimilarityTransform& to_local = frame.to_local;
    PatchRequest request;
    request.patch_local = &frame.patch_local;
    request.temperature = o.temperature;
    request.grammar = o.grammar;
    request.max_tokens = o.max_patch_tokens;
    request.interrupt = o.interrupt;
    request.boundary_tokens = frame.boundary_tokens;
    const Vec3 displacement = patch_frame::glue_displacement(frame);
    if (n_points > 0) {
      MM_ASSIGN_OR_RETURN(const SurfaceSamples local,
                          sample_surface(mesh, n_points, derive_seed(o.seed, seed_local_points, id), &patch.faces));
      request.local_points = pack_points(local, to_local);
      if (generator->wants_global_points())
        request.global_points =
            pack_points(global_samples, generator->global_points_in_patch_frame() ? to_local : SimilarityTransform{});
    }
    report.sample_seconds += seconds_since(stage);

    // Generate and decode, resampling a patch that decodes to nothing.
    stage = Clock::now();
    PostprocessedMesh decoded;
    PatchResult result;
    for (int attempt = 0; attempt <= o.retries; ++attempt) {
      pr.attempts = attempt + 1;
      request.seed = derive_seed(o.seed, seed_sampling, id, attempt);
      MM_ASSIGN_OR_RETURN(result, generator->generate(request));
      if (result.stop == StopReason::interrupted) return Status(ErrorCode::interrupted, "interrupted");
      decoded = patch_frame::decode_patch_tokens(result.tokens, result.stop == StopReason::eos,
                                                 generator->decode_swaps_xz());
      if (!decoded.mesh.faces.empty()) break;
      result.stop = StopReason::decode_failure;
    }
    pr.seconds = result.seconds;
    pr.prompt_tokens = result.prompt_tokens;
    pr.generated_tokens = result.tokens.size();
    pr.tokens_per_second = result.seconds > 0 ? result.tokens.size() / result.seconds : 0.0;
    pr.stop_reason = stop_reason_name(result.stop);
    tokens_total += result.tokens.size();
    report.generate_seconds += seconds_since(stage);

    // Back to the shape frame, glue, assemble.
    stage = Clock::now();
    Mesh generated = decoded.mesh;
    for (Vec3& v : generated.vertices) v = to_local.invert(v);
    const AssembleReport added = patch_frame::assemble_patch(assembler, generated, patch, id, to_local, displacement);
    for (int a = 0; a < 3; ++a) pr.displacement[a] = displacement[a] / to_shape.scale;
    pr.output_faces = added.added_faces;
    pr.merged_vertices = added.merged_vertices;
    pr.duplicate_faces = added.duplicate_faces;
    pr.split_faces = added.split_faces;
    if (!o.dump_dir.empty()) {
      Mesh input_part = extract_faces(mesh, patch.faces);
      invert_transform(input_part, to_shape);
      invert_transform(generated, to_shape);
      char name[64];
      std::snprintf(name, sizeof(name), "/patch_%04d_input.ply", id);
      MM_RETURN_IF_ERROR(write_mesh(o.dump_dir + name, input_part));
      if (!generated.faces.empty()) {
        std::snprintf(name, sizeof(name), "/patch_%04d_generated.ply", id);
        MM_RETURN_IF_ERROR(write_mesh(o.dump_dir + name, generated));
      }
    }
    report.assemble_seconds += seconds_since(stage);
    report.patches.push_back(pr);
    ++report.patches_generated;
    print_progress(o, step + 1, order.size(), pr, seconds_since(start), tokens_total, report.generate_seconds);
  }
  if (report.stopped_at_max_faces && !o.quiet)
    std::fprintf(stderr, "meshmosaic: stopped at --max-faces %lld after %zu of %zu patches\n",
                 static_cast<long long>(o.max_faces), report.patches_generated, report.patches_total);

  // ---- clean-up, orientation, back to the input frame, write ----
  stage = Clock::now();
  Mesh out = assembler.mesh();  // assembly dropped faces with a repeated corner and repeated faces
  const std::vector<int32_t>& face_patch = assembler.face_patch();
  if (out.faces.empty()) return model_error(o.input_path + ": no patch produced any face; nothing to write");
  fix_orientation(out);
  invert_transform(out, to_shape);
  if (o.color_patches) {
    out.face_colors.resize(out.faces.size());
    for (size_t f = 0; f < out.faces.size(); ++f) out.face_colors[f] = patch_color(face_patch[f]);
  }
  const EdgeStats edges = edge_stats(out);
  report.boundary_edges = edges.boundary_edges;
  report.non_manifold_edges = edges.non_manifold_edges;
  report.output_vertices = out.n_vertices();
  report.output_faces = out.n_faces();
  report.assemble_seconds += seconds_since(stage);
  if (o.interrupt && o.interrupt->load()) return Status(ErrorCode::interrupted, "interrupted");

  if (o.write_output) {
    stage = Clock::now();
    MM_RETURN_IF_ERROR(write_mesh(o.output_path, out));
    report.write_seconds = seconds_since(stage);
  }
  report.total_seconds = seconds_since(start);
  if (!o.report_path.empty()) MM_RETURN_IF_ERROR(write_text_atomically(o.report_path, report.to_json().dump(2) + "\n"));
  return report;
}

}  // namespace mm
