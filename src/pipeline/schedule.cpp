#include "meshmosaic/pipeline/schedule.h"

#include <algorithm>

#include "meshmosaic/pipeline/boundary.h"

namespace mm {

std::vector<int32_t> PatchSchedule::sequence() const {
  std::vector<int32_t> out;
  for (const std::vector<int32_t>& wave : waves) out.insert(out.end(), wave.begin(), wave.end());
  return out;
}

PatchSchedule schedule_patches(const Mesh& input, const std::vector<PatchInfo>& patches,
                               const std::vector<int32_t>& order, double margin) {
  const size_t n = patches.size();
  PatchSchedule schedule;
  schedule.parents.resize(n);
  schedule.wave.assign(n, -1);
  std::vector<BoundingBox> boxes(n);
  for (size_t p = 0; p < n; ++p) boxes[p] = bounding_box(input, patches[p].faces);
  std::vector<int32_t> earlier;  // ids of the patches before the current one
  std::vector<FaceGroup> groups;
  std::vector<int32_t> group_ids;
  for (const int32_t p : order) {
    std::vector<int32_t>& parents = schedule.parents[p];
    groups.clear();
    group_ids.clear();
    for (const int32_t q : earlier) {
      if (std::binary_search(patches[p].touching.begin(), patches[p].touching.end(), q)) {
        parents.push_back(q);  // a shared vertex: at distance 0
        continue;
      }
      groups.push_back({&patches[q].faces, boxes[q]});
      group_ids.push_back(q);
    }
    for (size_t g : groups_within_margin(input, patches[p].faces, groups, margin)) parents.push_back(group_ids[g]);
    std::sort(parents.begin(), parents.end());
    int32_t wave = 0;
    for (int32_t q : parents) wave = std::max(wave, schedule.wave[q] + 1);
    schedule.wave[p] = wave;
    if (static_cast<size_t>(wave) >= schedule.waves.size()) schedule.waves.resize(size_t(wave) + 1);
    schedule.waves[size_t(wave)].push_back(p);
    earlier.push_back(p);
  }
  return schedule;
}

}  // namespace mm
