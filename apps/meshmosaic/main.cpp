// `meshmosaic IN OUT [options]`: argument parsing only; the work is mm::run_meshmosaic.
#include <CLI/CLI.hpp>

#include <cstdio>

#include "meshmosaic/core/cli.h"
#include "meshmosaic/pipeline/run.h"

int main(int argc, char** argv) {
  constexpr const char* tool = "meshmosaic";
  mm::RunOptions options;
  CLI::App app{"meshmosaic: turn a reference shape into an artist mesh (MeshMosaic, local-to-global)"};
  app.add_option("input", options.input_path, "input mesh (.obj .ply .off .stl .drc)")->required();
  app.add_option("output", options.output_path, "output mesh, format from the extension")->required();
  app.add_option("--threads", options.threads, "worker threads (0 = all cores)");
  app.add_flag("--quiet,-q", options.quiet, "print nothing but errors");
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

  const auto summary = mm::run_meshmosaic(options);
  if (!summary.ok()) return mm::report_error(tool, summary.status());
  if (!options.quiet) {
    std::fprintf(stderr, "%s: %s: %zu faces -> %s: %zu faces (%zu degenerate dropped, %zu boundary edges, %zu non-manifold edges)\n",
                 tool, options.input_path.c_str(), summary->input_faces, options.output_path.c_str(),
                 summary->output_faces, summary->dropped_faces, summary->boundary_edges, summary->non_manifold_edges);
  }
  return 0;
}
