// `meshmosaic-trainset IN... --draws N --seed S --points P --patch-faces F --out FILE.bin`:
// argument parsing only; the work is mm::write_trainset (format: docs/demo-model.md).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <string>
#include <vector>

#include "meshmosaic/core/cli.h"
#include "meshmosaic/pipeline/training.h"

int main(int argc, char** argv) {
  constexpr const char* tool = "meshmosaic-trainset";
  mm::TrainsetOptions o;
  std::string up = "y";
  bool quiet = false;
  CLI::App app{"meshmosaic-trainset: per-patch training samples (random segmentation, BFS order, boundary "
               "tokens, target tokens, point clouds), tokenized and packed as inference does"};
  app.add_option("inputs", o.inputs, "input meshes (.obj .ply .off .stl .drc)")->required();
  app.add_option("--out", o.out, "training file to write (.bin)")->required();
  app.add_option("--draws", o.draws, "random segmentations per input")->capture_default_str();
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
  app.add_option("--up", up, "up axis for the patch order: x, y or z")->capture_default_str();
  app.add_flag("--global-in-patch-frame", o.training.global_in_patch_frame,
               "global cloud in the local frame (models with global_frame: patch)");
  app.add_flag("--quiet,-q", quiet, "print nothing but errors");
  app.set_version_flag("--version", std::string(tool) + " " + mm::version_string());
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return mm::report_error(tool, mm::usage_error(std::string(e.what()) + " (see --help)"));
  }
  if (up == "x") o.training.up_axis = 0;
  else if (up == "y") o.training.up_axis = 1;
  else if (up == "z") o.training.up_axis = 2;
  else return mm::report_error(tool, mm::usage_error("--up must be x, y or z"));
  const auto summary = mm::write_trainset(o);
  if (!summary.ok()) return mm::report_error(tool, summary.status());
  if (!quiet)
    std::fprintf(stderr, "%s: wrote %s: %llu samples, %llu target tokens, %llu bytes\n", tool, o.out.c_str(),
                 static_cast<unsigned long long>(summary->samples), static_cast<unsigned long long>(summary->tokens),
                 static_cast<unsigned long long>(summary->bytes));
  return 0;
}
