// The renderer: pixels of known shapes in every view, depth, colours, framing, bad options and
// the PNG written.
#include "meshmosaic/render/render.h"

#include <gtest/gtest.h>
#include <png.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <set>

#include "../mesh/test_util.h"

namespace mm {
namespace {

using testing_util::TempDir;

Mesh triangle(const Vec3& a, const Vec3& b, const Vec3& c) {
  Mesh m;
  m.vertices = {a, b, c};
  m.faces = {{0, 1, 2}};
  return m;
}

// An axis-aligned square at depth z (two triangles), of one colour.
void add_square(Mesh& m, double half, double z, const Rgb& color) {
  const int32_t base = static_cast<int32_t>(m.vertices.size());
  m.vertices.insert(m.vertices.end(), {{-half, -half, z}, {half, -half, z}, {half, half, z}, {-half, half, z}});
  m.faces.push_back({base, base + 1, base + 2});
  m.faces.push_back({base, base + 2, base + 3});
  m.face_colors.insert(m.face_colors.end(), 2, color);
}

// A unit cube whose six sides have six colours, in the order +x -x +y -y +z -z.
const Rgb kSideColors[6] = {{200, 0, 0}, {0, 200, 0}, {0, 0, 200}, {200, 200, 0}, {0, 200, 200}, {200, 0, 200}};

Mesh colored_cube(double half = 1.0) {
  Mesh m;
  for (int axis = 0; axis < 3; ++axis)
    for (int sign = 1; sign >= -1; sign -= 2) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      const int32_t base = static_cast<int32_t>(m.vertices.size());
      for (const auto& [su, sv] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}}) {
        Vec3 p;
        p[axis] = sign * half, p[u] = su * half, p[v] = sv * half;
        m.vertices.push_back(p);
      }
      m.faces.push_back({base, base + 1, base + 2});
      m.faces.push_back({base, base + 2, base + 3});
      m.face_colors.insert(m.face_colors.end(), 2, kSideColors[2 * axis + (sign < 0)]);
    }
  return m;
}

RenderOptions options_of(int size, std::vector<View> views = {View::front}, bool edges = false) {
  RenderOptions o;
  o.cell_size = size;
  o.views = std::move(views);
  o.edges = edges;
  return o;
}

size_t count_not(const Image& image, const Rgb& color, int x0 = 0, int y0 = 0, int w = -1, int h = -1) {
  if (w < 0) w = image.width, h = image.height;
  size_t n = 0;
  for (int y = y0; y < y0 + h; ++y)
    for (int x = x0; x < x0 + w; ++x) n += image.at(x, y) != color;
  return n;
}

std::set<Rgb> colors_of(const Image& image) {
  std::set<Rgb> out;
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x) out.insert(image.at(x, y));
  return out;
}

Rgb lit(const Rgb& c, double light) {
  const double k = kAmbient + (1 - kAmbient) * light;
  return {static_cast<uint8_t>(std::lround(c[0] * k)), static_cast<uint8_t>(std::lround(c[1] * k)),
          static_cast<uint8_t>(std::lround(c[2] * k))};
}

// The lower-left half of a square facing the camera: its pixels are where the framing puts them
// (a margin of 6 % of the cell, the longer side spanning the rest), lit from the front.
TEST(Render, KnownTriangleFillsItsPixels) {
  const Mesh m = triangle({-1, -1, 0}, {1, -1, 0}, {-1, 1, 0});
  const int size = 100;
  auto image = render_meshes({&m}, options_of(size));
  ASSERT_TRUE(image.ok()) << image.status().message();
  ASSERT_EQ(image->width, size);
  ASSERT_EQ(image->height, size);
  // The square spans pixels 6..94 on both axes; the triangle is below its diagonal from the
  // lower left (6, 94) over to the upper left (6, 6) and the lower right (94, 94).
  const Rgb full = lit(kSurfaceGrey, 1.0);
  EXPECT_EQ(image->at(20, 80), full);
  EXPECT_EQ(image->at(7, 93), full);
  EXPECT_EQ(image->at(50, 52), full);  // just below the diagonal
  EXPECT_EQ(image->at(50, 47), kBackground);
  EXPECT_EQ(image->at(80, 20), kBackground);
  EXPECT_EQ(image->at(3, 50), kBackground);  // in the margin
  EXPECT_EQ(image->at(50, 97), kBackground);
  // Its area: half of 88 x 88 pixels, give or take the pixels its border crosses.
  const double area = 0.5 * 88 * 88;
  EXPECT_NEAR(static_cast<double>(count_not(*image, kBackground)), area, 0.5 * 3 * 88);
  EXPECT_EQ(colors_of(*image), (std::set<Rgb>{kBackground, full}));

  // Both sides are lit alike: the other winding gives the same picture.
  const Mesh flipped = triangle({-1, -1, 0}, {-1, 1, 0}, {1, -1, 0});
  auto back = render_meshes({&flipped}, options_of(size));
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->rgb, image->rgb);

  // With edges: the sides are drawn, the inside is not.
  auto edged = render_meshes({&m}, options_of(size, {View::front}, true));
  ASSERT_TRUE(edged.ok());
  EXPECT_EQ(edged->at(20, 80), full);
  EXPECT_EQ(edged->at(50, 93), kEdgeColor);  // the bottom side, at y = 94
  EXPECT_EQ(edged->at(6, 50), kEdgeColor);   // the left side, at x = 6
  EXPECT_EQ(edged->at(50, 50), kEdgeColor);  // the diagonal
  EXPECT_EQ(edged->at(80, 20), kBackground);
}

// Edges are drawn on triangles large enough to show them; a dense mesh in a small cell is shaded.
TEST(Render, SmallTrianglesGetNoEdges) {
  Mesh dense;
  const int n = 40;  // a grid of 2 n^2 triangles, about 3 pixels each in a 64-pixel cell
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) dense.vertices.push_back({double(i) / n, double(j) / n, 0});
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const int32_t v = j * (n + 1) + i;
      dense.faces.push_back({v, v + 1, v + n + 2});
      dense.faces.push_back({v, v + n + 2, v + n + 1});
    }
  auto small = render_meshes({&dense}, options_of(64, {View::front}, true));
  ASSERT_TRUE(small.ok());
  EXPECT_EQ(colors_of(*small), (std::set<Rgb>{kBackground, lit(kSurfaceGrey, 1.0)}));
  auto large = render_meshes({&dense}, options_of(640, {View::front}, true));
  ASSERT_TRUE(large.ok());
  EXPECT_EQ(colors_of(*large), (std::set<Rgb>{kBackground, lit(kSurfaceGrey, 1.0), kEdgeColor}));
}

// Lambert light from the camera, over an ambient floor: a face turned by 60 degrees gets half.
TEST(Render, LightFollowsTheAngleToTheCamera) {
  const double c = std::cos(M_PI / 3), s = std::sin(M_PI / 3);
  // A triangle in the plane through the x axis whose normal is 60 degrees away from +z.
  const Mesh m = triangle({-1, -c, -s}, {1, -c, -s}, {0, c, s});
  auto image = render_meshes({&m}, options_of(64));
  ASSERT_TRUE(image.ok());
  EXPECT_EQ(image->at(32, 40), lit(kSurfaceGrey, 0.5));
}

TEST(Render, TheNearerFaceHidesTheFartherInAnyOrder) {
  const Rgb red{220, 0, 0}, blue{0, 0, 220};
  Mesh near_last, near_first;
  add_square(near_last, 1.0, 0.0, red);
  add_square(near_last, 0.5, 1.0, blue);
  add_square(near_first, 0.5, 1.0, blue);
  add_square(near_first, 1.0, 0.0, red);
  for (const Mesh* m : {&near_last, &near_first}) {
    auto image = render_meshes({m}, options_of(64));
    ASSERT_TRUE(image.ok());
    EXPECT_EQ(image->at(32, 32), lit(blue, 1.0));
    EXPECT_EQ(image->at(8, 8), lit(red, 1.0));
  }
}

// Which side of a coloured cube each view sees, for each up axis. After the up axis is turned
// onto +y, front looks from +z, side from +x, top from +y.
TEST(Render, EveryViewSeesItsSide) {
  const Mesh cube = colored_cube();
  enum { px, nx, py, ny, pz, nz };
  struct Case {
    int up;
    View view;
    int side;
  };
  const Case cases[] = {
      {1, View::front, pz}, {1, View::side, px}, {1, View::top, py},
      // z up: (x, y, z) -> (x, z, -y), so the camera at +z sees -y, the one above sees +z.
      {2, View::front, ny}, {2, View::side, px}, {2, View::top, pz},
      // x up: (x, y, z) -> (-y, x, z).
      {0, View::front, pz}, {0, View::side, ny}, {0, View::top, px},
  };
  for (const Case& c : cases) {
    RenderOptions o = options_of(48, {c.view});
    o.up_axis = c.up;
    auto image = render_meshes({&cube}, o);
    ASSERT_TRUE(image.ok());
    EXPECT_EQ(image->at(24, 24), lit(kSideColors[c.side], 1.0)) << "up " << c.up << " view " << view_name(c.view);
    EXPECT_EQ(colors_of(*image).size(), 2u) << "up " << c.up << " view " << view_name(c.view);
  }
  // The iso view sees +x, +y and +z (each lit by its angle to (1, 0.8, 1.4)) and no other side.
  auto iso = render_meshes({&cube}, options_of(96, {View::iso}));
  ASSERT_TRUE(iso.ok());
  const Vec3 toward = Vec3(1, 0.8, 1.4).normalized();
  const std::set<Rgb> seen = colors_of(*iso);
  EXPECT_EQ(seen, (std::set<Rgb>{kBackground, lit(kSideColors[px], toward.x()), lit(kSideColors[py], toward.y()),
                                 lit(kSideColors[pz], toward.z())}));
}

TEST(Render, EmptyDegenerateAndNonFiniteMeshes) {
  const Mesh empty;
  const Mesh collinear = triangle({0, 0, 0}, {1, 1, 1}, {2, 2, 2});
  const Mesh one_point = triangle({1, 2, 3}, {1, 2, 3}, {1, 2, 3});
  for (const Mesh* m : {&empty, &collinear, &one_point}) {
    for (const View v : {View::iso, View::front, View::side, View::top}) {
      auto image = render_meshes({m}, options_of(32, {v}, true));
      ASSERT_TRUE(image.ok()) << image.status().message();
      EXPECT_EQ(count_not(*image, kBackground), 0u) << view_name(v);
    }
  }
  // A face with a non-finite corner is left out; the others are drawn and framed without it.
  Mesh partly = triangle({-1, -1, 0}, {1, -1, 0}, {-1, 1, 0});
  const Mesh whole = partly;
  partly.vertices.push_back({std::numeric_limits<double>::quiet_NaN(), 0, 0});
  partly.vertices.push_back({std::numeric_limits<double>::infinity(), 5, 0});
  partly.faces.push_back({0, 3, 4});
  auto drawn = render_meshes({&partly}, options_of(64));
  auto reference = render_meshes({&whole}, options_of(64));
  ASSERT_TRUE(drawn.ok() && reference.ok());
  EXPECT_EQ(drawn->rgb, reference->rgb);
  // A face indexing a missing vertex is bad input.
  Mesh broken = whole;
  broken.faces.push_back({0, 1, 7});
  auto refused = render_meshes({&broken}, options_of(64));
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), ErrorCode::bad_input);
}

TEST(Render, PointsAreDots) {
  Mesh cloud;
  cloud.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  auto image = render_meshes({&cloud}, options_of(64));
  ASSERT_TRUE(image.ok());
  EXPECT_EQ(colors_of(*image), (std::set<Rgb>{kBackground, kEdgeColor}));
  EXPECT_EQ(image->at(32, 32), kBackground);
  cloud.vertex_colors.assign(4, Rgb{10, 200, 30});
  auto colored = render_meshes({&cloud}, options_of(64));
  ASSERT_TRUE(colored.ok());
  EXPECT_EQ(colors_of(*colored), (std::set<Rgb>{kBackground, Rgb{10, 200, 30}}));
}

// Face colours first, then the mean of the corners' vertex colours.
TEST(Render, FacesTakeTheirColours) {
  Mesh m = triangle({-1, -1, 0}, {1, -1, 0}, {-1, 1, 0});
  m.vertex_colors = {{30, 60, 90}, {60, 90, 120}, {90, 120, 150}};
  auto by_vertices = render_meshes({&m}, options_of(64));
  ASSERT_TRUE(by_vertices.ok());
  EXPECT_EQ(by_vertices->at(16, 48), lit({60, 90, 120}, 1.0));
  m.face_colors = {{250, 10, 10}};
  auto by_face = render_meshes({&m}, options_of(64));
  ASSERT_TRUE(by_face.ok());
  EXPECT_EQ(by_face->at(16, 48), lit({250, 10, 10}, 1.0));
}

// One column per mesh, one row per view; each mesh fills its cell, unless the frame is shared.
TEST(Render, LayoutAndSharedFrame) {
  const Mesh big = colored_cube(2.0), small = colored_cube(0.5), mid = colored_cube(1.0);
  auto image = render_meshes({&big, &small, &mid}, options_of(40, {View::front, View::top}));
  ASSERT_TRUE(image.ok());
  EXPECT_EQ(image->width, 120);
  EXPECT_EQ(image->height, 80);
  const size_t filled = count_not(*image, kBackground, 0, 0, 40, 40);
  EXPECT_GT(filled, 1000u);
  for (int column = 0; column < 3; ++column)
    for (int row = 0; row < 2; ++row)
      EXPECT_EQ(count_not(*image, kBackground, 40 * column, 40 * row, 40, 40), filled) << column << " " << row;

  RenderOptions shared = options_of(40, {View::front});
  shared.same_frame = true;
  auto framed = render_meshes({&big, &small}, shared);
  ASSERT_TRUE(framed.ok());
  const double big_pixels = static_cast<double>(count_not(*framed, kBackground, 0, 0, 40, 40));
  const double small_pixels = static_cast<double>(count_not(*framed, kBackground, 40, 0, 40, 40));
  EXPECT_EQ(big_pixels, static_cast<double>(filled));
  EXPECT_NEAR(small_pixels / big_pixels, 1.0 / 16, 0.02);
}

TEST(Render, OptionsOutOfRangeAreUsageErrors) {
  const Mesh cube = colored_cube();
  std::vector<const Mesh*> many(1000, &cube);
  struct Case {
    std::vector<const Mesh*> meshes;
    RenderOptions options;
  };
  RenderOptions no_views = options_of(64);
  no_views.views.clear();
  RenderOptions bad_up = options_of(64);
  bad_up.up_axis = 3;
  const Case cases[] = {
      {{}, options_of(64)},          {{&cube}, options_of(15)},   {{&cube}, options_of(kMaxCellSize + 1)},
      {{&cube}, no_views},           {{&cube}, bad_up},           {many, options_of(kMaxCellSize)},
  };
  for (const Case& c : cases) {
    auto image = render_meshes(c.meshes, c.options);
    ASSERT_FALSE(image.ok());
    EXPECT_EQ(image.status().code(), ErrorCode::usage) << image.status().message();
  }
}

TEST(Render, ViewNames) {
  auto views = parse_views("top,iso,front,side");
  ASSERT_TRUE(views.ok());
  EXPECT_EQ(*views, (std::vector<View>{View::top, View::iso, View::front, View::side}));
  for (const char* bad : {"", "iso,", ",iso", "ISO", "iso front", "back"}) {
    auto parsed = parse_views(bad);
    ASSERT_FALSE(parsed.ok()) << bad;
    EXPECT_EQ(parsed.status().code(), ErrorCode::usage);
  }
}

// The PNG holds the image's pixels (read back with libpng); a bad path leaves no file.
TEST(Render, PngHoldsThePixels) {
  TempDir dir;
  const Mesh cube = colored_cube();
  auto image = render_meshes({&cube, &cube}, options_of(50, {View::iso, View::top}, true));
  ASSERT_TRUE(image.ok());
  const std::string path = dir.file("cube.png");
  ASSERT_TRUE(write_png(path, *image).ok());
  png_image png{};
  png.version = PNG_IMAGE_VERSION;
  ASSERT_TRUE(png_image_begin_read_from_file(&png, path.c_str())) << png.message;
  EXPECT_EQ(png.width, 100u);
  EXPECT_EQ(png.height, 100u);
  png.format = PNG_FORMAT_RGB;
  std::vector<uint8_t> pixels(PNG_IMAGE_SIZE(png));
  ASSERT_TRUE(png_image_finish_read(&png, nullptr, pixels.data(), 0, nullptr)) << png.message;
  EXPECT_EQ(pixels, image->rgb);

  const Status missing_dir = write_png(dir.file("no/such/dir/x.png"), *image);
  EXPECT_EQ(missing_dir.code(), ErrorCode::bad_input);
  size_t files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.file(""))) files += entry.is_regular_file();
  EXPECT_EQ(files, 1u);
}

}  // namespace
}  // namespace mm
