// Colours of one surface carried to the points of another (`meshmosaic --keep-colors`), and the
// colours of patches.
#pragma once

#include <cstdint>
#include <vector>

#include "meshmosaic/mesh/mesh.h"

namespace mm {

// True when `mesh` has vertex colours or face colours.
bool has_colors(const Mesh& mesh);

// The colour of `surface` at the point of it nearest to each of `points` (exactly nearest, over
// every triangle): interpolated between the triangle's vertex colours, or its face colour when
// the surface has only those. (n_points, 3); empty when the surface has no colours or no faces.
std::vector<Rgb> colors_at_nearest_points(const Mesh& surface, const std::vector<Vec3>& points);

// The colour of patch (or label) `patch`: bright and distinct from its neighbours' in number,
// the same in every tool (--color-patches, meshmosaic-render --labels).
Rgb patch_color(int32_t patch);
// patch_color of each label: (n_labels, 3), e.g. face colours from a face's patch.
std::vector<Rgb> patch_colors(const std::vector<int32_t>& labels);

}  // namespace mm
