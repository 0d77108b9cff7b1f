#include "meshmosaic/pipeline/training.h"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/pipeline/order.h"
#include "meshmosaic/pipeline/schedule.h"
#include "meshmosaic/pipeline/centroid_grid.h"
#include "meshmosaic/pipeline/segment.h"
#include "patch_frame.h"

namespace mm {

namespace {

using patch_frame::derive_seed;

Status validate(const TrainingOptions& o) {
  if (o.patch_faces < 1 || o.patch_faces > 1000000) return usage_error("--patch-faces must be in [1, 1000000]");
  if (o.n_points < 0 || o.n_points > kMaxTrainsetPoints)
    return usage_error("--points must be in [0, " + std::to_string(kMaxTrainsetPoints) + "]");
  if (o.max_boundary_faces < 0) return usage_error("max boundary faces must be >= 0");
  if (!(o.boundary_margin >= 0) || !std::isfinite(o.boundary_margin))
    return usage_error("--boundary-margin must be a non-negative number");
  if (o.up_axis < 0 || o.up_axis > 2) return usage_error("--up must be x, y or z");
  if (o.segment == SegmentMode::labels) return usage_error("--segment labels:FILE is not supported for training samples");
  return {};
}

// Little-endian writer that tracks the size (for the file bound) and keeps the first error.
static_assert(std::endian::native == std::endian::little, "the training file is written little-endian");
class Writer {
 public:
  explicit Writer(AtomicFile& out) : out_(out) {}
  template <class T>
  void put(const T& v) { bytes(&v, sizeof(T)); }
  template <class T>
  void put_array(const std::vector<T>& v) { bytes(v.data(), v.size() * sizeof(T)); }
  void bytes(const void* p, size_t n) {
    if (status_.ok()) status_ = out_.write(p, n);
    size_ += n;
  }
  uint64_t size() const { return size_; }
  const Status& status() const { return status_; }

 private:
  AtomicFile& out_;
  uint64_t size_ = 0;
  Status status_;
};

constexpr char kMagic[8] = {'M', 'M', 'T', 'R', 'A', 'I', 'N', '\0'};
constexpr uint32_t kVersion = 1;
constexpr uint32_t kPointFeats = 6;
constexpr long kSampleCountOffset = 24;

}  // namespace

Result<TrainingDraw> make_training_draw(Mesh mesh, uint64_t seed, const TrainingOptions& o) {
  MM_RETURN_IF_ERROR(validate(o));
  // The same load path as run_meshmosaic: cleaned, then the shape frame.
  const CleanReport cleaned = clean_mesh(mesh);
  if (mesh.faces.empty()) return input_error("no faces left after removing degenerate faces");
  apply_transform(mesh, normalization_transform(bounding_box(mesh), 0.95));

  SegmentOptions segment_options;
  segment_options.mode = o.segment;
  segment_options.patch_faces = o.patch_faces;
  segment_options.seed = seed;
  segment_options.up_axis = o.up_axis;
  MM_ASSIGN_OR_RETURN(Segmentation segmentation,
                      segment_mesh(mesh, segment_options, cleaned.input_face, cleaned.n_input_faces));
  const std::vector<PatchInfo> patches = describe_patches(mesh, segmentation.labels, segmentation.n_patches);

  TrainingDraw draw;
  BoundaryOptions boundary_options;
  boundary_options.max_faces = o.max_boundary_faces;
  boundary_options.margin = o.boundary_margin * bounding_box(mesh).diagonal();
  // Patches in the sequence run_meshmosaic assembles them, each seeing its parents only.
  const PatchSchedule schedule =
      schedule_patches(mesh, patches, bfs_patch_order(patches, o.up_axis), boundary_options.margin);
  draw.order = schedule.sequence();
  draw.labels = std::move(segmentation.labels);

  SurfaceSamples global_samples;
  if (o.n_points > 0) {
    MM_ASSIGN_OR_RETURN(global_samples,
                        sample_surface(mesh, o.n_points, derive_seed(seed, patch_frame::seed_global_points, 0)));
  }
  // Ground truth stands in for generated faces: the input faces of the patches before this one,
  // in the shape frame, as one mesh (earlier_faces maps its faces back to the input's), or the
  // oracle's assembly of their target tokens.
  std::vector<int32_t> earlier_faces;
  const double index_cell = patch_frame::boundary_index_cell(mesh, o.patch_faces);
  CentroidGrid earlier_index(index_cell);  // of earlier_faces, by position in that list
  double max_face_reach = 0;                // over the input's faces, centroid to corner
  for (const Face& t : mesh.faces) {
    const Vec3 c = (mesh.vertices[t[0]] + mesh.vertices[t[1]] + mesh.vertices[t[2]]) / 3.0;
    for (int32_t v : t) max_face_reach = std::max(max_face_reach, (mesh.vertices[v] - c).norm());
  }
  Assembler oracle_assembly(index_cell);
  for (size_t step = 0; step < draw.order.size(); ++step) {
    const int32_t id = draw.order[step];
    const PatchInfo& patch = patches[id];
    const std::vector<int32_t>& parents = schedule.parents[id];
    patch_frame::PatchFrame frame;
    if (o.oracle_boundary) {
      frame = patch_frame::prepare_patch_frame(oracle_assembly, mesh, patch.faces, boundary_options, parents);
    } else {
      const auto nearby = [&](const BoundingBox& box) {
        NearbyFaces n;
        std::vector<int32_t> input_faces;
        for (int32_t e : earlier_index.faces_in(box)) {
          if (!std::binary_search(parents.begin(), parents.end(), draw.labels[earlier_faces[e]])) continue;
          n.ids.push_back(e);
          input_faces.push_back(earlier_faces[e]);
        }
        n.mesh = patch_frame::extract_faces(mesh, input_faces);
        return n;
      };
      frame = patch_frame::prepare_patch_frame(nearby, max_face_reach, mesh, patch.faces, boundary_options);
    }

    TrainingPatch tp;
    tp.patch_id = id;
    tp.order_index = static_cast<int32_t>(step);
    tp.input_faces = patch.faces;
    for (int32_t f : frame.boundary) {
      tp.boundary_faces.push_back(o.oracle_boundary ? f : earlier_faces[f]);
      tp.boundary_patches.push_back(o.oracle_boundary ? oracle_assembly.face_patch()[f] : draw.labels[earlier_faces[f]]);
    }
    tp.to_local = frame.to_local;
    tp.boundary_tokens = frame.boundary_tokens;
    // Exactly the oracle's tokens: what a perfect model would generate for this patch.
    MM_ASSIGN_OR_RETURN(Tokenization target, tokenize(frame.patch_local, TokenizeMode::in_frame));
    tp.target_tokens = std::move(target.serialization.tokens);
    if (o.oracle_boundary) {  // as run_meshmosaic assembles the oracle's answer
      Mesh generated = patch_frame::decode_patch_tokens(tp.target_tokens, true, false).mesh;
      for (Vec3& v : generated.vertices) v = frame.to_local.invert(v);
      patch_frame::assemble_patch(oracle_assembly, generated, patch, id, frame.to_local,
                                  patch_frame::glue_displacement(frame));
    }
    if (o.n_points > 0) {
      MM_ASSIGN_OR_RETURN(const SurfaceSamples local,
                          sample_surface(mesh, o.n_points, derive_seed(seed, patch_frame::seed_local_points, id), &patch.faces));
      tp.local_points = patch_frame::pack_points(local, frame.to_local);
      tp.global_points =
          patch_frame::pack_points(global_samples, o.global_in_patch_frame ? frame.to_local : SimilarityTransform{});
    }
    draw.patches.push_back(std::move(tp));
    for (int32_t f : patch.faces) {
      const Face& t = mesh.faces[f];
      earlier_index.add(static_cast<int32_t>(earlier_faces.size()),
                        (mesh.vertices[t[0]] + mesh.vertices[t[1]] + mesh.vertices[t[2]]) / 3.0);
      earlier_faces.push_back(f);
    }
  }
  draw.mesh = std::move(mesh);
  return draw;
}

Result<TrainsetSummary> write_trainset(const TrainsetOptions& o) {
  if (o.inputs.empty()) return usage_error("at least one input mesh is required");
  if (o.inputs.size() > static_cast<size_t>(kMaxTrainsetInputs))
    return usage_error("at most " + std::to_string(kMaxTrainsetInputs) + " input meshes");
  if (o.draws < 1 || o.draws > kMaxTrainsetDraws)
    return usage_error("--draws must be in [1, " + std::to_string(kMaxTrainsetDraws) + "]");
  if (o.out.empty()) return usage_error("--out FILE is required");
  MM_RETURN_IF_ERROR(validate(o.training));
  MM_RETURN_IF_ERROR(check_output_file(o.out));

  std::vector<Mesh> meshes;
  for (const std::string& path : o.inputs) {
    MM_ASSIGN_OR_RETURN(Mesh m, read_mesh(path));
    meshes.push_back(std::move(m));
  }

  MM_ASSIGN_OR_RETURN(AtomicFile file, AtomicFile::open(o.out));
  Writer w(file);
  TrainsetSummary summary;
  w.bytes(kMagic, sizeof(kMagic));
  w.put(kVersion);
  w.put(static_cast<uint32_t>(o.training.n_points));
  w.put(kPointFeats);
  w.put(static_cast<uint32_t>(o.inputs.size()));
  w.put(uint64_t{0});  // sample count, patched at the end (offset 24)
  for (const std::string& path : o.inputs) {
    const std::string name = std::filesystem::path(path).filename().string();
    w.put(static_cast<uint32_t>(name.size()));
    w.bytes(name.data(), name.size());
  }
  for (size_t i = 0; i < meshes.size(); ++i) {
    for (int d = 0; d < o.draws; ++d) {
      const uint64_t seed = mix64(mix64(o.seed ^ 0x747261696e736574ULL) ^ ((static_cast<uint64_t>(i) << 32) | static_cast<uint32_t>(d)));
      auto draw = make_training_draw(meshes[i], seed, o.training);
      if (!draw.ok()) return Status(draw.status().code(), o.inputs[i] + ": " + draw.status().message());
      for (const TrainingPatch& p : draw->patches) {
        const uint64_t sample_bytes = 10 * 4 + 4 * 8 + 4 * (p.boundary_tokens.size() + p.target_tokens.size()) +
                                      4 * (p.local_points.size() + p.global_points.size());
        if (w.size() + sample_bytes > kMaxTrainsetBytes)
          return usage_error(o.out + ": the training file would exceed 16 GiB; use fewer draws or points");
        w.put(static_cast<uint32_t>(i));
        w.put(static_cast<uint32_t>(d));
        w.put(static_cast<uint32_t>(p.patch_id));
        w.put(static_cast<uint32_t>(p.order_index));
        w.put(static_cast<uint32_t>(draw->order.size()));
        w.put(static_cast<uint32_t>(p.input_faces.size()));
        w.put(static_cast<uint32_t>(p.boundary_faces.size()));
        w.put(static_cast<uint32_t>(p.boundary_tokens.size()));
        w.put(static_cast<uint32_t>(p.target_tokens.size()));
        w.put(uint32_t{0});  // reserved
        for (int a = 0; a < 3; ++a) w.put(p.to_local.center[a]);
        w.put(p.to_local.scale);
        w.put_array(p.boundary_tokens);
        w.put_array(p.target_tokens);
        w.put_array(p.local_points);
        w.put_array(p.global_points);
        ++summary.samples;
        summary.tokens += p.target_tokens.size();
      }
      MM_RETURN_IF_ERROR(w.status());  // a full disk stops the run here, not after every draw
    }
  }
  MM_RETURN_IF_ERROR(w.status());
  if (std::fseek(file.stream(), kSampleCountOffset, SEEK_SET) != 0) {
    return internal_error(o.out + ": cannot seek: " + std::strerror(errno));
  }
  MM_RETURN_IF_ERROR(file.write(&summary.samples, sizeof(summary.samples)));
  MM_RETURN_IF_ERROR(file.commit());
  summary.bytes = w.size();
  return summary;
}

}  // namespace mm
