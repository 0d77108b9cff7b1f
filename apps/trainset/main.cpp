// `meshmosaic-trainset IN... --draws N --seed S --points P --patch-faces F --out FILE.bin`:
// argument parsing only; the work is mm::write_trainset (format: docs/demo-model.md).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <string>
#include <vector>

#include "../common/parse.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/pipeline/training.h"

int main(int argc, char** argv) {
  constexpr const char* tool = "meshmosaic-trainset";
  mm::TrainsetOptions o;
  std::string up = "y";
  std::string segment = "random";
  bool quiet = false;
  CLI::App app{"meshmosaic-trainset: per-patch training samples (segmentation, BFS order, boundary "
               "tokens, target tokens, point clouds), tokenized and packed as inference does"};
  app.add_option("inputs", o.inputs, "input meshes (" + mm::mesh_extensions(true) + ")")->required();
  app.add_option("--out", o.out, "training file to write (.bin)")->required();
  app.add_option("--draws", o.draws, "segmentations per input (each with its own seed)")->capture_default_str();
  app.add_option("--segment", segment, "random (the recipe), or auto | components | none: as inference cuts")
      ->capture_default_str();
  app.add_option("--seed", o.seed, "random seed")->capture_default_str();
  app.add_option("--points", o.training.n_points, "points per cloud (0 = no clouds)")->capture_default_str();
  app.add_option("--patch-faces", o.training.patch_faces,
                 "mean input faces per patch: N_seg = round(N_f / F * U[0.5, 2.5])")
      ->capture_default_str();
  app.add_option("--max-boundary-faces", o.training.max_boundary_faces, "boundary faces per patch at most")
      ->capture_default_str();
  app.add_option("--boundary-margin", o.training.boundary_margin,
                 "boundary faces lie within this fraction of the bounding-box diagonal")
      ->capture_default_str();
  app.add_option("--up", up, "up axis, x, y or z: the patch order and auto's splits start at the bottom")->capture_default_str();
  app.add_flag("--oracle-boundary", o.training.oracle_boundary,
               "boundary from the oracle's assembly of the earlier patches (requantized on their own grids, "
               "glued), as a perfect generation leaves it, instead of their input faces");
  app.add_flag("--global-in-patch-frame", o.training.global_in_patch_frame,
               "global cloud in the local frame (models with global_frame: patch)");
  app.add_flag("--quiet,-q", quiet, "print nothing but errors");
  app.set_version_flag("--version", std::string(tool) + " " + mm::version_string());
  mm::add_formats_flag(app);
  if (const auto exit_code = mm::parse_command_line(app, argc, argv, tool)) return *exit_code;
  const mm::Result<int> up_axis = mm::parse_up_axis(up);
  if (!up_axis.ok()) return mm::report_error(tool, up_axis.status());
  o.training.up_axis = *up_axis;
  const mm::Result<mm::SegmentOptions> segment_mode = mm::parse_segment_mode(segment);
  if (!segment_mode.ok()) return mm::report_error(tool, segment_mode.status());
  o.training.segment = segment_mode->mode;
  const auto summary = mm::write_trainset(o);
  if (!summary.ok()) return mm::report_error(tool, summary.status());
  if (!quiet)
    std::fprintf(stderr, "%s: wrote %s: %llu samples, %llu target tokens, %llu bytes\n", tool, o.out.c_str(),
                 static_cast<unsigned long long>(summary->samples), static_cast<unsigned long long>(summary->tokens),
                 static_cast<unsigned long long>(summary->bytes));
  return 0;
}
