// Tokenizer throughput on a ~100K-face mesh: full DeepMesh chain, raw serialization, decoding and
// post-processing; plus a pathological non-manifold star. Prints the best and the median of
// several runs (the machine is shared; compare ratios from one run).
//   bench_tokenizer [repeats=7]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <vector>

#include "../mesh/shapes.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/tokenizer/tokenizer.h"

namespace {

using Clock = std::chrono::steady_clock;

struct Timing {
  double best = 0, median = 0;
};

Timing time_it(int repeats, const std::function<void()>& fn) {
  std::vector<double> t;
  for (int i = 0; i < repeats; ++i) {
    const auto a = Clock::now();
    fn();
    t.push_back(std::chrono::duration<double>(Clock::now() - a).count());
  }
  std::sort(t.begin(), t.end());
  return {t.front(), t[t.size() / 2]};
}

// n separate triangles that all share vertex 0 (a vertex that is the centre of n fans).
mm::Mesh star(int n, uint64_t seed) {
  mm::Rng rng(seed);
  mm::Mesh m;
  m.vertices.emplace_back(0, 0, 0);
  for (int i = 0; i < n; ++i) {
    const double a = 2 * 3.14159265358979 * i / n;
    const double z = rng.uniform() - 0.5;
    m.vertices.emplace_back(std::cos(a), std::sin(a), z);
    m.vertices.emplace_back(std::cos(a + 0.5 / n), std::sin(a + 0.5 / n), z + 0.01);
    m.faces.push_back({0, 2 * i + 1, 2 * i + 2});
  }
  return m;
}

void report(const char* what, size_t faces, const Timing& t) {
  std::printf("%-34s %8zu faces  best %8.1f ms  median %8.1f ms  (%.2f us/face)\n", what, faces, 1e3 * t.best,
              1e3 * t.median, 1e6 * t.best / static_cast<double>(faces));
}

}  // namespace

int main(int argc, char** argv) {
  const int repeats = argc > 1 ? std::max(1, std::atoi(argv[1])) : 7;
  const mm::Mesh mesh = mm::test_shapes::torus(224, 224, 1);
  std::printf("torus: %zu vertices, %zu faces; %d repeats\n", mesh.vertices.size(), mesh.faces.size(), repeats);

  auto tok = mm::tokenize(mesh);
  if (!tok.ok()) {
    std::fprintf(stderr, "tokenize failed: %s\n", tok.status().message().c_str());
    return 1;
  }
  const mm::Serialization& s = tok->serialization;
  std::printf("after A.5: %zu vertices, %zu faces, %zu fans, %zu tokens (%.3f tokens/face)\n", s.stats.vertices,
              s.stats.faces, s.stats.fans, s.stats.tokens, s.stats.tokens_per_face());

  report("tokenize (A.5 + A.6 + A.7)", mesh.faces.size(), time_it(repeats, [&] { (void)mm::tokenize(mesh); }));
  report("  A.5 preprocessing only", mesh.faces.size(),
         time_it(repeats, [&] { (void)mm::deepmesh_preprocess(mesh); }));
  report("  serialize (A.6 + A.7) only", s.stats.faces, time_it(repeats, [&] { (void)mm::serialize(tok->mesh); }));
  report("tokenize raw (--no-preprocess)", mesh.faces.size(),
         time_it(repeats, [&] { (void)mm::tokenize(mesh, mm::TokenizeMode::raw); }));
  report("detokenize", s.stats.faces, time_it(repeats, [&] { (void)mm::detokenize(s.tokens); }));
  const mm::Mesh soup = mm::detokenize(s.tokens).soup();
  report("detokenize + soup()", s.stats.faces, time_it(repeats, [&] { (void)mm::detokenize(s.tokens).soup(); }));
  report("postprocess (merge, unique, orient)", s.stats.faces,
         time_it(repeats, [&] { (void)mm::postprocess_decoded(soup); }));
  std::vector<float> logits(mm::vocab::vocab_size);
  report("grammar accept + mask, every token", s.stats.faces, time_it(repeats, [&] {
           mm::TokenGrammar g;
           for (mm::Token t : s.tokens) {
             g.apply_mask(logits);
             g.accept(t);
           }
         }));

  const mm::Mesh st = star(100000, 2);
  auto star_tok = mm::tokenize(st);
  std::printf("star: %zu faces around one vertex -> %zu fans\n", st.faces.size(),
              star_tok.ok() ? star_tok->serialization.stats.fans : 0);
  report("tokenize star (non-manifold)", st.faces.size(), time_it(repeats, [&] { (void)mm::tokenize(st); }));
  return 0;
}
