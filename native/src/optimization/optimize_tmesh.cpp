// T-mesh optimization (Myles et al. 2010, Section 5.3): the public entry point optimizeTMesh. It checks the options
// and the input T-mesh, runs the Optimizer on a PatchLayout of the fine quads and gathers the statistics and the
// per-patch geometric error of the result.
#include "optimization/optimizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

namespace tmesh {

using opt::errorUnit;
using opt::Optimizer;

namespace {

using Optimized = std::pair<TMesh, OptimizationStats>;

/// One run of the Optimizer on a PatchLayout of `initial`: the T-mesh and the optimizer's counts.
Optimized optimizeOnce(const QuadMesh& quads, const TMesh& initial, const OptimizationOptions& options,
                       const ProgressCallback& progress) {
  PatchLayout layout(quads);
  for (const TMeshPatch& P : initial.patches) layout.addFace(LayoutFace{}, P.quads);
  std::string why;
  TMESH_REQUIRE(layout.validateAll(&why), "T-mesh optimization: the input T-mesh is not a valid layout: " << why);
  Optimizer opt(quads, layout, options, progress);
  opt.run();
  opt.stats.maxPatchArea = options.maxPatchArea;
  return {tmeshFromLayout(layout), opt.stats};
}

/// The optimization under a target area bound (areaIsTarget): at most the count asked for (area / bound), the
/// closest from below that the runs find. Patches do not all grow to the bound, so the first run gives more than
/// asked. While every run is above the count, the next bound follows count ~ bound^-k through the last two runs
/// (k = 1 after the first, clamped to [0.25, 2]); once two runs bracket the count (one above, one at or below), the
/// next bound is their geometric mean. At most kTargetRounds runs; they end at exactly the count, or when a run
/// from above gives no fewer patches than the first (the singularities and features need them: the fewest is kept).
Optimized optimizeToTarget(const QuadMesh& quads, const TMesh& initial, OptimizationOptions options,
                           const ProgressCallback& progress) {
  const double asked = opt::quadArea(quads) / options.maxPatchArea;
  const double most = std::floor(asked + 1e-9);
  const auto count = [](const Optimized& o) { return double(o.first.patches.size()); };
  const auto better = [&](double c, double than) { // at or below the count and closer; else fewer
    return c <= most ? (than > most || c > than) : (than > most && c < than);
  };
  Optimized best = optimizeOnce(quads, initial, options, progress);
  best.second.targetRounds = 1;
  const double first = count(best);
  double above = 0, below = 0; // bounds of the closest runs above / at or below the count (0: none yet)
  double lastBound = options.maxPatchArea, lastCount = first, prevBound = 0, prevCount = 0;
  (first > most ? above : below) = options.maxPatchArea;
  for (int round = 1; round < kTargetRounds && count(best) != most && above > 0; ++round) {
    if (below > 0) {
      options.maxPatchArea = std::sqrt(above * below);
    } else {
      double k = 1;
      if (prevBound > 0)
        k = lastCount < prevCount ? std::log(prevCount / lastCount) / std::log(lastBound / prevBound) : 0.25;
      options.maxPatchArea = lastBound * std::pow(lastCount / asked, 1 / std::clamp(k, 0.25, 2.0));
    }
    Optimized next = optimizeOnce(quads, initial, options, progress);
    const double c = count(next);
    if (below == 0 && c > most && c >= first) break; // no fewer patches: the layout needs them
    prevBound = lastBound, prevCount = lastCount, lastBound = options.maxPatchArea, lastCount = c;
    (c > most ? above : below) = options.maxPatchArea;
    if (better(c, count(best))) {
      best = std::move(next);
      best.second.targetRounds = round + 1;
    }
  }
  return best;
}

} // namespace

OptimizationResult optimizeTMesh(const QuadMesh& quads, const TMesh& initial, const OptimizationOptions& options,
                                 const ProgressCallback& progress) {
  validate(options);
  TMESH_REQUIRE(int(initial.quadPatch.size()) == quads.Q.rows(),
                "T-mesh optimization: the T-mesh has " << initial.quadPatch.size() << " quads, the quad mesh "
                                                       << quads.Q.rows());
  const auto t0 = std::chrono::steady_clock::now();
  reportProgress(progress, "optimize", 0.0);
  // A patch count asked for: a target area bound on this surface (the pipeline turns it into one on the whole mesh).
  const OptimizationOptions resolved = withTargetArea(options, opt::quadArea(quads));
  auto [tmesh, stats] = resolved.areaIsTarget && resolved.maxPatchArea > 0
                            ? optimizeToTarget(quads, initial, resolved, progress)
                            : optimizeOnce(quads, initial, resolved, progress);
  OptimizationResult result;
  result.tmesh = std::move(tmesh);
  OptimizationStats& s = stats;
  s.patchesBefore = int(initial.patches.size());
  s.patchesAfter = int(result.tmesh.patches.size());
  s.tJointsBefore = initial.stats.tJoints;
  s.tJointsAfter = result.tmesh.stats.tJoints;
  // Keep the construction numbers of the initial T-mesh; the counts are the optimized mesh's.
  TMeshStats ts = initial.stats;
  ts.patches = result.tmesh.stats.patches;
  ts.vertices = result.tmesh.stats.vertices;
  ts.tJoints = result.tmesh.stats.tJoints;
  ts.extraordinary = result.tmesh.stats.extraordinary;
  ts.edges = result.tmesh.stats.edges;
  result.tmesh.stats = ts;
  result.tmesh.warnings = initial.warnings;
  const double quadEdge = opt::meanQuadEdge(quads);
  const double quadSize = quads.Q.rows() > 0 ? opt::quadArea(quads) / double(quads.Q.rows()) : 0.0;
  for (const TMeshPatch& P : result.tmesh.patches) {
    s.maxAspect = std::max(s.maxAspect, P.aspect);
    s.longestPatch = std::max(s.longestPatch, std::max(P.length, P.width) * quadEdge);
    s.largestPatch = std::max(s.largestPatch, double(P.quads.size()) * quadSize);
  }
  if (options.maxError > 0) {
    const double diagonal = errorUnit(quads);
    double weighted = 0, area = 0;
    for (int p = 0; p < int(result.tmesh.patches.size()); ++p) {
      const double e = patchGeometricError(quads, result.tmesh, p, diagonal);
      result.patchError.push_back(e);
      s.maxError = std::max(s.maxError, e);
      const double a = double(result.tmesh.patches[p].quads.size());
      weighted += a * e;
      area += a;
    }
    s.meanError = area > 0 ? weighted / area : 0;
  }
  if (options.validate) {
    const std::string bad = validateTMesh(quads, result.tmesh);
    TMESH_CHECK(bad.empty(), "T-mesh optimization produced an invalid T-mesh: " << bad);
  }
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  result.stats = s;
  reportProgress(progress, "optimize", 1.0);
  return result;
}

} // namespace tmesh
