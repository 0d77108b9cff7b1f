#include "meshmosaic/render/render.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mm {
namespace {

constexpr double kMargin = 0.06;         // of the cell, on each side
constexpr double kEdgeHalfWidth = 0.55;  // pixels either side of an edge's centre line
constexpr double kInsideSlack = 1e-9;    // of a barycentric weight
// Triangles smaller than this on screen (pixels) get no edges: they would be all edge, and a dense
// mesh in a small picture would come out black.
constexpr double kMinEdgedArea = 12.0;

// A rotation (never a reflection, so the shape is not mirrored) turning `up_axis` onto +y.
Vec3 turn_up(const Vec3& p, int up_axis) {
  if (up_axis == 2) return {p.x(), p.z(), -p.y()};
  if (up_axis == 0) return {-p.y(), p.x(), p.z()};
  return p;
}

// The camera of a view: `toward` points at the camera, `right` and `up` span the picture.
struct Camera {
  Vec3 toward, right, up;
};

Camera camera_of(View view) {
  Camera c;
  switch (view) {
    case View::front: c.toward = {0, 0, 1}; break;
    case View::side: c.toward = {1, 0, 0}; break;
    case View::top: c.toward = {0, 1, 0}; break;
    case View::iso: c.toward = Vec3(1, 0.8, 1.4).normalized(); break;
  }
  // Seen from above, the picture's up is -z: the front of the shape is at the bottom.
  const Vec3 world_up = view == View::top ? Vec3(0, 0, -1) : Vec3(0, 1, 0);
  c.up = (world_up - world_up.dot(c.toward) * c.toward).normalized();
  c.right = c.up.cross(c.toward);
  return c;
}

// 2D extent of projected points.
struct Extent {
  double min_x = std::numeric_limits<double>::infinity(), min_y = min_x;
  double max_x = -min_x, max_y = -min_x;
  void add(double x, double y) {
    min_x = std::min(min_x, x), max_x = std::max(max_x, x);
    min_y = std::min(min_y, y), max_y = std::max(max_y, y);
  }
  void add(const Extent& e) {
    if (e.empty()) return;
    add(e.min_x, e.min_y);
    add(e.max_x, e.max_y);
  }
  bool empty() const { return !(min_x <= max_x); }
};

// The vertices of `mesh` as the camera sees them: picture x, y and depth (larger is nearer).
// Non-finite vertices get NaN and are skipped by whoever reads them.
std::vector<Vec3> project(const Mesh& mesh, const Camera& camera, int up_axis) {
  std::vector<Vec3> out(mesh.n_vertices());  // (n_vertices, 3): x, y, depth
  for (size_t v = 0; v < mesh.n_vertices(); ++v) {
    const Vec3 p = turn_up(mesh.vertices[v], up_axis);
    out[v] = p.allFinite() ? Vec3(p.dot(camera.right), p.dot(camera.up), p.dot(camera.toward))
                           : Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
  }
  return out;
}

Extent extent_of(const std::vector<Vec3>& projected) {
  Extent e;
  for (const Vec3& p : projected)
    if (p.allFinite()) e.add(p.x(), p.y());
  return e;
}

Rgb face_color(const Mesh& mesh, size_t f) {
  if (mesh.face_colors.size() == mesh.n_faces()) return mesh.face_colors[f];
  if (mesh.vertex_colors.size() == mesh.n_vertices()) {
    int sum[3] = {0, 0, 0};
    for (const int32_t v : mesh.faces[f])
      for (int c = 0; c < 3; ++c) sum[c] += mesh.vertex_colors[v][c];
    return {static_cast<uint8_t>((sum[0] + 1) / 3), static_cast<uint8_t>((sum[1] + 1) / 3),
            static_cast<uint8_t>((sum[2] + 1) / 3)};
  }
  return kSurfaceGrey;
}

Rgb shade(const Rgb& color, double light) {
  const double k = kAmbient + (1.0 - kAmbient) * light;
  return {static_cast<uint8_t>(std::lround(color[0] * k)), static_cast<uint8_t>(std::lround(color[1] * k)),
          static_cast<uint8_t>(std::lround(color[2] * k))};
}

// One cell of the picture with its depth buffer.
class Cell {
 public:
  Cell(Image& image, std::vector<double>& depth, int x0, int y0, int size)
      : image_(image), depth_(depth), x0_(x0), y0_(y0), size_(size) {}

  // Picture coordinates (x, y up) to pixel coordinates within the image (y down).
  void set_frame(const Extent& e) {
    const double span = std::max(e.max_x - e.min_x, e.max_y - e.min_y);
    scale_ = span > 0 && std::isfinite(span) ? size_ * (1 - 2 * kMargin) / span : 1.0;
    mid_x_ = 0.5 * (e.min_x + e.max_x), mid_y_ = 0.5 * (e.min_y + e.max_y);
  }
  Vec3 to_pixels(const Vec3& p) const {
    return {x0_ + 0.5 * size_ + (p.x() - mid_x_) * scale_, y0_ + 0.5 * size_ - (p.y() - mid_y_) * scale_, p.z()};
  }

  // Fills the pixels whose centre lies in the triangle (either winding) and is nearer than what
  // is there; with `edges`, those within kEdgeHalfWidth of a side take the edge colour (when the
  // triangle is large enough to show them).
  void triangle(const Vec3& a, const Vec3& b, const Vec3& c, const Rgb& fill, bool edges) {
    const double area = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());  // twice, signed
    if (!(std::abs(area) > 1e-12)) return;  // edge-on, degenerate or NaN
    const double side[3] = {(c - b).head<2>().norm(), (a - c).head<2>().norm(), (b - a).head<2>().norm()};
    edges = edges && std::abs(area) >= 2 * kMinEdgedArea;
    const int x_lo = std::max(x0_, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
    const int x_hi = std::min(x0_ + size_ - 1, static_cast<int>(std::ceil(std::max({a.x(), b.x(), c.x()}))));
    const int y_lo = std::max(y0_, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
    const int y_hi = std::min(y0_ + size_ - 1, static_cast<int>(std::ceil(std::max({a.y(), b.y(), c.y()}))));
    for (int y = y_lo; y <= y_hi; ++y) {
      const double py = y + 0.5;
      for (int x = x_lo; x <= x_hi; ++x) {
        const double px = x + 0.5;
        // Barycentric weights of a, b, c: the sub-triangles opposite each corner.
        const double w0 = ((b.x() - px) * (c.y() - py) - (b.y() - py) * (c.x() - px)) / area;
        const double w1 = ((c.x() - px) * (a.y() - py) - (c.y() - py) * (a.x() - px)) / area;
        const double w2 = 1.0 - w0 - w1;
        // A little slack, so that rounding opens no gap along a side two triangles share.
        if (w0 < -kInsideSlack || w1 < -kInsideSlack || w2 < -kInsideSlack) continue;
        const double z = w0 * a.z() + w1 * b.z() + w2 * c.z();
        double& nearest = depth_[static_cast<size_t>(y) * image_.width + x];
        if (!(z > nearest)) continue;
        nearest = z;
        // A weight times twice the area over the opposite side is the distance to that side.
        const double to_side = std::min({w0 * std::abs(area) / side[0], w1 * std::abs(area) / side[1],
                                         w2 * std::abs(area) / side[2]});
        put(x, y, edges && to_side < kEdgeHalfWidth ? kEdgeColor : fill);
      }
    }
  }

  // A round dot of `radius` pixels, depth tested (points of a cloud).
  void dot(const Vec3& p, double radius, const Rgb& color) {
    const int x_lo = std::max(x0_, static_cast<int>(std::floor(p.x() - radius)));
    const int x_hi = std::min(x0_ + size_ - 1, static_cast<int>(std::ceil(p.x() + radius)));
    const int y_lo = std::max(y0_, static_cast<int>(std::floor(p.y() - radius)));
    const int y_hi = std::min(y0_ + size_ - 1, static_cast<int>(std::ceil(p.y() + radius)));
    for (int y = y_lo; y <= y_hi; ++y)
      for (int x = x_lo; x <= x_hi; ++x) {
        const double dx = x + 0.5 - p.x(), dy = y + 0.5 - p.y();
        if (dx * dx + dy * dy > radius * radius) continue;
        double& nearest = depth_[static_cast<size_t>(y) * image_.width + x];
        if (!(p.z() > nearest)) continue;
        nearest = p.z();
        put(x, y, color);
      }
  }

 private:
  void put(int x, int y, const Rgb& color) {
    uint8_t* px = &image_.rgb[3 * (static_cast<size_t>(y) * image_.width + x)];
    px[0] = color[0], px[1] = color[1], px[2] = color[2];
  }

  Image& image_;
  std::vector<double>& depth_;  // (height, width) of the whole image
  int x0_, y0_, size_;
  double scale_ = 1, mid_x_ = 0, mid_y_ = 0;
};

void draw_mesh(Cell& cell, const Mesh& mesh, const std::vector<Vec3>& projected, const Camera& camera,
               int up_axis, int cell_size, bool edges) {
  std::vector<Vec3> pixels(projected.size());  // (n_vertices, 3): pixel x, y, depth
  for (size_t v = 0; v < projected.size(); ++v) pixels[v] = cell.to_pixels(projected[v]);
  if (mesh.faces.empty()) {
    const double radius = std::max(1.0, cell_size / 200.0);
    const bool colored = mesh.vertex_colors.size() == mesh.n_vertices();
    for (size_t v = 0; v < pixels.size(); ++v)
      if (pixels[v].allFinite()) cell.dot(pixels[v], radius, colored ? mesh.vertex_colors[v] : kEdgeColor);
    return;
  }
  for (size_t f = 0; f < mesh.n_faces(); ++f) {
    const Face& face = mesh.faces[f];
    const Vec3 normal = face_cross(mesh, f);
    const double norm = normal.norm();
    if (!(norm > 0) || !std::isfinite(norm)) continue;
    const double light = std::abs(turn_up(normal, up_axis).dot(camera.toward)) / norm;
    cell.triangle(pixels[face[0]], pixels[face[1]], pixels[face[2]], shade(face_color(mesh, f), light), edges);
  }
}

}  // namespace

const char* view_name(View view) {
  switch (view) {
    case View::iso: return "iso";
    case View::front: return "front";
    case View::side: return "side";
    case View::top: return "top";
  }
  return "?";
}

Result<std::vector<View>> parse_views(std::string_view list) {
  std::vector<View> views;
  size_t start = 0;
  while (start <= list.size()) {
    const size_t end = std::min(list.find(',', start), list.size());
    const std::string_view name = list.substr(start, end - start);
    bool known = false;
    for (const View v : {View::iso, View::front, View::side, View::top})
      if (name == view_name(v)) views.push_back(v), known = true;
    if (!known) return usage_error("--views: each view must be iso, front, side or top, not '" + std::string(name) + "'");
    start = end + 1;
  }
  return views;
}

Result<Image> render_meshes(const std::vector<const Mesh*>& meshes, const RenderOptions& options) {
  if (meshes.empty()) return usage_error("nothing to render: no mesh");
  if (options.views.empty()) return usage_error("nothing to render: no view");
  if (options.cell_size < 16 || options.cell_size > kMaxCellSize)
    return usage_error("--size must be in 16.." + std::to_string(kMaxCellSize) + ", not " + std::to_string(options.cell_size));
  if (options.up_axis < 0 || options.up_axis > 2) return usage_error("--up must be x, y or z");
  const int64_t width = static_cast<int64_t>(meshes.size()) * options.cell_size;
  const int64_t height = static_cast<int64_t>(options.views.size()) * options.cell_size;
  if (width * height > kMaxImagePixels)
    return usage_error("a picture of " + std::to_string(width) + " x " + std::to_string(height) +
                       " pixels is above the limit of " + std::to_string(kMaxImagePixels) + " pixels: fewer meshes, views or a smaller --size");
  for (size_t m = 0; m < meshes.size(); ++m)
    for (const Face& face : meshes[m]->faces)
      for (const int32_t v : face)
        if (v < 0 || static_cast<size_t>(v) >= meshes[m]->n_vertices())
          return input_error("mesh " + std::to_string(m + 1) + ": a face indexes a missing vertex");

  Image image;
  image.width = static_cast<int>(width), image.height = static_cast<int>(height);
  image.rgb.resize(static_cast<size_t>(width * height) * 3);
  for (size_t i = 0; i < image.rgb.size(); i += 3)
    std::copy(kBackground.begin(), kBackground.end(), image.rgb.begin() + static_cast<std::ptrdiff_t>(i));
  std::vector<double> depth(static_cast<size_t>(width * height), -std::numeric_limits<double>::infinity());

  for (size_t row = 0; row < options.views.size(); ++row) {
    const Camera camera = camera_of(options.views[row]);
    std::vector<std::vector<Vec3>> projected(meshes.size());
    Extent shared;
    for (size_t m = 0; m < meshes.size(); ++m) {
      projected[m] = project(*meshes[m], camera, options.up_axis);
      shared.add(extent_of(projected[m]));
    }
    for (size_t m = 0; m < meshes.size(); ++m) {
      Cell cell(image, depth, static_cast<int>(m) * options.cell_size, static_cast<int>(row) * options.cell_size,
                options.cell_size);
      const Extent own = options.same_frame ? shared : extent_of(projected[m]);
      if (own.empty()) continue;  // nothing finite to draw
      cell.set_frame(own);
      draw_mesh(cell, *meshes[m], projected[m], camera, options.up_axis, options.cell_size, options.edges);
    }
  }
  return image;
}

}  // namespace mm
