// Pictures of meshes for people to judge a result by: flat shading with the triangle edges drawn,
// faces in their patch colours, one square cell per mesh and view (meshmosaic-render,
// meshmosaic --preview). A small software rasteriser: no GPU or display needed.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"

namespace mm {

// Where the camera looks from, after the up axis is turned onto +y: front from +z, side from +x,
// top from +y (the front at the bottom of the picture), iso from (1, 0.8, 1.4).
enum class View { iso, front, side, top };

const char* view_name(View view);
// "iso,front,side,top" (any of them, in any order, comma separated). Usage error otherwise.
Result<std::vector<View>> parse_views(std::string_view list);

struct RenderOptions {
  int cell_size = 320;              // pixels of each square cell
  std::vector<View> views{View::iso};
  int up_axis = 1;                  // 0 x, 1 y, 2 z: the axis drawn upwards
  bool same_frame = false;          // one scale and centre for all meshes, so sizes compare
  bool edges = true;                // triangle edges drawn over the shading (of triangles of 12+ pixels)
};

constexpr int kMaxCellSize = 4096;
constexpr int64_t kMaxImagePixels = int64_t{1} << 26;  // bounds the image and its depth buffer

struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // (height, width, 3), rows from the top
  Rgb at(int x, int y) const {
    const size_t i = 3 * (static_cast<size_t>(y) * width + x);
    return {rgb[i], rgb[i + 1], rgb[i + 2]};
  }
};

// Colours of the picture.
inline constexpr Rgb kBackground{255, 255, 255};
inline constexpr Rgb kSurfaceGrey{232, 232, 232};
inline constexpr Rgb kEdgeColor{45, 45, 45};
inline constexpr double kAmbient = 0.3;  // light from the camera: ambient + (1 - ambient) |cos|

// One column per mesh (left to right), one row per view (top to bottom). A face takes its face
// colour, else the mean of its corners' vertex colours, else grey; both sides are lit alike. A
// mesh with no faces is drawn as its vertices (a point cloud). Usage errors: no mesh, no view,
// a cell size out of 16..kMaxCellSize, an image above kMaxImagePixels; bad_input for a face
// indexing a missing vertex. Non-finite vertices are left out.
Result<Image> render_meshes(const std::vector<const Mesh*>& meshes, const RenderOptions& options);

// A file as the renderer draws it: a mesh (`read_mesh`), or a point cloud as a mesh of vertices
// only, with its colours.
Result<Mesh> read_render_input(const std::string& path);

// 8-bit RGB PNG (libpng), written atomically; bad_input when the path cannot be written.
Status write_png(const std::string& path, const Image& image);

}  // namespace mm
