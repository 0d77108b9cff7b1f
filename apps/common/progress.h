// Progress of a pipeline run on stderr, as the apps show it: a live line on a terminal, one line
// per patch otherwise. Header only, like the rest of apps/common.
#pragma once

#include <cstdio>
#include <string>

#include "meshmosaic/pipeline/run.h"

namespace mm {

// ", candidates (fit, tokens, stop): 0.81 812 eos, [0.93 790 eos], ..." with the kept one in
// brackets; empty for a patch of one candidate.
inline std::string candidate_scores(const PatchReport& patch) {
  if (patch.candidates.size() < 2) return {};
  std::string text = ", candidates (fit, tokens, stop):";
  for (size_t c = 0; c < patch.candidates.size(); ++c) {
    const CandidateReport& k = patch.candidates[c];
    char item[96];
    std::snprintf(item, sizeof(item), "%s %s%.2f %zu %s%s", c ? "," : "", c == patch.chosen ? "[" : "", k.fit.fit,
                  k.generated_tokens, k.stop_reason.c_str(), c == patch.chosen ? "]" : "");
    text += item;
  }
  return text;
}

inline ProgressCallback stderr_progress(std::string tool, bool terminal) {
  return [tool = std::move(tool), terminal](const RunProgress& p) {
    if (p.stage == RunStage::load)
      for (const std::string& note : p.report->input_notes) std::fprintf(stderr, "%s: note: %s\n", tool.c_str(), note.c_str());
    if (p.patch == nullptr) return;
    const RunReport& r = *p.report;
    const PatchReport& patch = *p.patch;
    const size_t done = r.patches_generated, total = p.patches_total;
    if (terminal) {
      const double rate = r.generate_seconds > 0 ? r.generated_tokens / r.generate_seconds : 0.0;
      const double left = done > 0 ? p.elapsed_seconds / done * (total - done) : 0.0;
      std::fprintf(stderr, "\r%s: patch %zu/%zu  %zu faces  %.1f tok/s  %.0fs elapsed  ~%.0fs left   ", tool.c_str(), done,
                   total, patch.output_faces, rate, p.elapsed_seconds, left);
      if (done == total) std::fprintf(stderr, "\n");
    } else {
      std::fprintf(stderr, "%s: patch %zu/%zu (id %d): %zu input faces, %zu boundary faces, %zu tokens, %zu faces, %s, fit %.2f%s, %.2fs%s\n",
                   tool.c_str(), done, total, patch.id, patch.input_faces, patch.boundary_faces, patch.generated_tokens,
                   patch.output_faces, patch.stop_reason.c_str(), patch.fit.fit, patch.poor ? " (poor)" : "", patch.seconds,
                   candidate_scores(patch).c_str());
    }
  };
}

// The run's fit in words and figures, e.g. "fit 0.91 (good; F1 0.93, normals 0.96, 0 holes in 1 output
// edges), 2 of 40 patches poor, 2 fell back".
inline std::string fit_summary(const RunReport& r) {
  char text[256];
  std::snprintf(text, sizeof(text), "fit %.2f (%s; F1 %.2f, normals %.2f, %zu open edges away from the input's border), %zu of %zu patches poor, %zu fell back",
                r.fit.fit, r.fit_words(), r.fit.f1, r.fit.normal_agreement, r.fit.open_edges_inside, r.poor_patches,
                r.patches_generated, r.fallback_patches);
  return text;
}

// One warning line when the result is poor (nothing otherwise).
inline void print_poor_fit_warning(const std::string& tool, const RunReport& r) {
  if (!r.poor()) return;
  std::fprintf(stderr, "%s: warning: the output fits the input poorly (fit %.2f, below %.2f: %zu of %zu patches poor, %zu kept as generated); try --candidates, --min-fit or --fallback decimate\n",
               tool.c_str(), r.fit.fit, r.min_fit, r.poor_patches, r.patches_generated, r.poor_patches_kept());
}

// The line after a run that stopped early at --max-faces (nothing otherwise).
inline void print_max_faces_stop(const std::string& tool, const RunReport& r, int64_t max_faces) {
  if (!r.stopped_at_max_faces) return;
  std::fprintf(stderr, "%s: stopped at --max-faces %lld after %zu of %zu patches\n", tool.c_str(),
               static_cast<long long>(max_faces), r.patches_generated, r.patches_total);
}

}  // namespace mm
