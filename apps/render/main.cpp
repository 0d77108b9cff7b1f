// meshmosaic-render IN... --out OUT.png: pictures of meshes side by side (one column per mesh, one
// row per view), flat shaded with their edges, faces in their patch colours.
#include <CLI/CLI.hpp>

#include <string>
#include <vector>

#include "../common/parse.h"
#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/mesh/colors.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/pipeline/segment.h"
#include "meshmosaic/render/render.h"

int main(int argc, char** argv) {
  constexpr const char* tool = "meshmosaic-render";
  std::vector<std::string> inputs, labels;
  std::string out, views = "iso", up = "y";
  mm::RenderOptions options;
  bool no_edges = false;
  CLI::App app{"meshmosaic-render: meshes side by side in a PNG, flat shaded with their triangle edges", tool};
  app.add_option("IN", inputs, "meshes or point clouds (" + mm::mesh_extensions() + "), one column each")->required();
  app.add_option("--out", out, "PNG file to write")->required();
  app.add_option("--size", options.cell_size, "pixels of each square cell (16-4096, default 320)");
  app.add_option("--views", views, "views, one row each: iso, front, side, top, comma separated (default iso)");
  app.add_option("--up", up, "up axis x, y or z (default y)");
  app.add_flag("--same-frame", options.same_frame, "one scale and centre for all meshes, so their sizes compare");
  app.add_flag("--no-edges", no_edges, "shading only, no triangle edges");
  app.add_option("--labels", labels,
                 "labels file of the input at the same position (one label per face, as --segment labels: reads): "
                 "faces coloured per label; repeat for the next inputs");
  app.set_version_flag("--version", std::string(tool) + " " + mm::version_string());
  mm::add_formats_flag(app);
  if (const auto exit_code = mm::parse_command_line(app, argc, argv, tool)) return *exit_code;

  options.edges = !no_edges;
  auto parsed_views = mm::parse_views(views);
  if (!parsed_views.ok()) return mm::report_error(tool, parsed_views.status());
  options.views = *parsed_views;
  auto up_axis = mm::parse_up_axis(up);
  if (!up_axis.ok()) return mm::report_error(tool, up_axis.status());
  options.up_axis = *up_axis;
  if (labels.size() > inputs.size())
    return mm::report_error(tool, mm::usage_error("more --labels files (" + std::to_string(labels.size()) +
                                                  ") than inputs (" + std::to_string(inputs.size()) + ")"));
  if (const mm::Status status = mm::check_output_file(out); !status.ok()) return mm::report_error(tool, status);

  std::vector<mm::Mesh> meshes;
  for (size_t i = 0; i < inputs.size(); ++i) {
    auto mesh = mm::read_render_input(inputs[i]);
    if (!mesh.ok()) return mm::report_error(tool, mesh.status());
    if (i < labels.size()) {
      if (mesh->faces.empty())
        return mm::report_error(tool, mm::usage_error(inputs[i] + ": a point cloud has no faces to colour by --labels"));
      // The labels file as --segment labels: reads it, one label per face of the file as read.
      mm::SegmentOptions by_labels;
      by_labels.mode = mm::SegmentMode::labels;
      by_labels.labels_path = labels[i];
      const auto segmentation = mm::segment_mesh(*mesh, by_labels);
      if (!segmentation.ok()) return mm::report_error(tool, segmentation.status());
      mesh->face_colors = mm::patch_colors(segmentation->labels);
    }
    meshes.push_back(std::move(*mesh));
  }
  std::vector<const mm::Mesh*> pointers;
  for (const mm::Mesh& mesh : meshes) pointers.push_back(&mesh);
  auto image = mm::render_meshes(pointers, options);
  if (!image.ok()) return mm::report_error(tool, image.status());
  if (const mm::Status status = mm::write_png(out, *image); !status.ok()) return mm::report_error(tool, status);
  return 0;
}
