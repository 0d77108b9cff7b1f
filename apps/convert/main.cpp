// meshmosaic-convert IN OUT: a mesh from any format read to any format written, with its colours
// (the formats' own rules: README). The report page's viewer takes its meshes as GLB from it.
#include <CLI/CLI.hpp>

#include <string>

#include "../common/parse.h"
#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/mesh/io.h"

int main(int argc, char** argv) {
  constexpr const char* tool = "meshmosaic-convert";
  std::string input, output;
  CLI::App app{"meshmosaic-convert: a mesh from one format to another, colours kept where both hold them", tool};
  app.add_option("IN", input, "mesh (" + mm::mesh_extensions(true) + ")")->required();
  app.add_option("OUT", output, "mesh to write (" + mm::mesh_extensions(true) + ")")->required();
  app.set_version_flag("--version", std::string(tool) + " " + mm::version_string());
  mm::add_formats_flag(app);
  if (const auto exit_code = mm::parse_command_line(app, argc, argv, tool)) return *exit_code;

  if (const mm::Status status = mm::check_output_file(output); !status.ok()) return mm::report_error(tool, status);
  auto mesh = mm::read_mesh(input);
  if (!mesh.ok()) return mm::report_error(tool, mesh.status());
  if (const mm::Status status = mm::write_mesh(output, *mesh); !status.ok()) return mm::report_error(tool, status);
  return 0;
}
