// T-mesh optimization (Myles et al. 2010, Section 5.3): the public entry point optimizeTMesh. It checks the options
// and the input T-mesh, runs the Optimizer on a PatchLayout of the fine quads and gathers the statistics and the
// per-patch geometric error of the result.
#include "optimization/optimizer.h"

#include <chrono>

namespace tmesh {

using opt::errorUnit;
using opt::Optimizer;

OptimizationResult optimizeTMesh(const QuadMesh& quads, const TMesh& initial, const OptimizationOptions& options,
                                 const ProgressCallback& progress) {
  validate(options);
  TMESH_REQUIRE(int(initial.quadPatch.size()) == quads.Q.rows(),
                "T-mesh optimization: the T-mesh has " << initial.quadPatch.size() << " quads, the quad mesh "
                                                       << quads.Q.rows());
  const auto t0 = std::chrono::steady_clock::now();
  reportProgress(progress, "optimize", 0.0);
  PatchLayout layout(quads);
  for (const TMeshPatch& P : initial.patches) layout.addFace(LayoutFace{}, P.quads);
  std::string why;
  TMESH_REQUIRE(layout.validateAll(&why), "T-mesh optimization: the input T-mesh is not a valid layout: " << why);

  Optimizer opt(quads, layout, options, progress);
  opt.run();
  OptimizationResult result;
  result.tmesh = tmeshFromLayout(layout);
  OptimizationStats& s = opt.stats;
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
  for (const TMeshPatch& P : result.tmesh.patches) s.maxAspect = std::max(s.maxAspect, P.aspect);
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
