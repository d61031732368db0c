#pragma once
/// T-mesh optimization (Myles, Pietroni, Kovacs, Zorin 2010, "Feature-aligned T-meshes", Section 5.3).
///
/// Starts from a valid T-mesh (the initial construction of Section 5.2) and lowers the energy
///
///   E = sum over patches P of (1/L + 1/W) (1 + w(aspect / maxAspect - 1)) (1 + w(error / maxError - 1)),
///
/// times (1 + w(area / maxPatchArea - 1)) where an area bound is set (not in the paper: a size control for the user;
/// a bound on the area, not on the length, so that halving a patch that is too large always lowers its penalty),
///
/// w(t) = k t^3 for t > 0 and 0 otherwise (the paper's multiplicative penalties, k = penaltyWeight), with L, W the parametric length and
/// width in fine quads (P / 2A of the paper), aspect = max(L, W) / min(L, W) and error the geometric approximation
/// error below. Three operations act on the fine-quad layout (PatchLayout) and keep every face a valid rectangle:
///  - refinement: split a patch into two halves by a parametric line across its length or width;
///  - extension: grow a patch across one of its sides by d rows into the patches in front (which shrink, vanish, or
///    split where they stick out sideways), d at most the depth of the first row of patches in front;
///  - relocation: move the regularly attached set RA^c of a side by d steps forward or backward.
/// For extensions and relocations every valid d is evaluated and the best kept. The operations sit in a priority
/// queue ordered by their energy decrease; the best one is applied, the faces it changed and their neighbours get a
/// new version (older operations on them are dropped) and new operations; each popped operation is evaluated again
/// before it is applied, so the energy decreases strictly at every step and the loop ends.
///
/// Geometric error (Section 5.3, "Geometric approximation constraint"): per patch, 8 x 8 surface samples on a
/// uniform grid of its parametric rectangle (bilinear on the fine quads); a cubic Bezier curve through the two end
/// samples of every row and every column is fitted to the 8 samples by least squares (a 2 x 2 system per curve). The
/// error is the root mean square of the residuals over the 16 curves, divided by the bounding-box diagonal (the
/// paper sums squared residuals weighted by area; the RMS keeps the bound in fractions of the model size, like the
/// paper's "0.02 of the model diameter").

#include "tmesh/errors.h"
#include "tmesh/options.h"
#include "tmesh/quad_mesh.h"
#include "tmesh/tmesh.h"

#include <string>
#include <vector>

namespace tmesh {

/// Defaults: the initialisers; ranges: kOptimizationOptionFields below.
struct OptimizationOptions {
  /// Upper bound alpha_0 of the parametric aspect ratio max(L, W) / min(L, W) (penalty above it); 0: no bound.
  double maxAspect = 4.0;
  /// Upper bound epsilon_0 of the geometric error (fraction of the bounding diagonal); 0: no bound (the error is
  /// then not computed).
  double maxError = 0.0;
  /// Upper bound on a patch's area, model units squared (its fine quads times their mean area); 0: no bound.
  double maxPatchArea = 0.0;
  /// A patch count the user asks for (0: none), at most this many patches: turned into maxPatchArea = surface area /
  /// targetPatches with areaIsTarget (the pipeline does it on the whole mesh, so that loose parts share the bound).
  int targetPatches = 0;
  /// maxPatchArea is a target: at most area / maxPatchArea patches, the closest count from below that up to
  /// kTargetRounds runs find (the bound rescaled by count / asked, then bisected once two runs bracket the count;
  /// patches do not all reach the bound); where the singularities and features need more patches, the fewest found.
  bool areaIsTarget = false;
  /// Weight k of the penalties, w(t) = k t^3 for t > 0 (the paper uses k = 1: a soft bound that long patches exceed
  /// where they save much energy; the larger k, the closer the bounds hold).
  double penaltyWeight = 1000.0;
  bool refine = true;   ///< consider refinements
  bool extend = true;   ///< consider extensions
  bool relocate = true; ///< consider relocations
  /// Largest d evaluated for one extension or relocation (longer ones are not considered).
  int maxMoveSteps = 256;
  /// A relocation's search along d stops after this many steps without a better energy (every step validates
  /// the faces along the moved set).
  int relocationPatience = 4;
  /// Cap on applied operations (the loop also ends when no operation lowers the energy).
  int maxOperations = 100000;
  /// Run the full T-mesh validation at the end (AlgorithmFailure if it fails).
  bool validate = true;
};

/// The range of every numeric OptimizationOptions member.
inline constexpr OptionField<OptimizationOptions> kOptimizationOptionFields[] = {
    {"maxAspect", &OptimizationOptions::maxAspect, OptionRange::atLeast(1).withZero("off")},
    {"maxError", &OptimizationOptions::maxError, OptionRange::atLeast(0).withZero("off")},
    {"maxPatchArea", &OptimizationOptions::maxPatchArea, OptionRange::atLeast(0).withZero("off")},
    {"targetPatches", &OptimizationOptions::targetPatches, OptionRange::atLeast(0).withZero("off")},
    {"penaltyWeight", &OptimizationOptions::penaltyWeight, OptionRange::atLeast(0)},
    {"maxMoveSteps", &OptimizationOptions::maxMoveSteps, OptionRange::atLeast(1)},
    {"relocationPatience", &OptimizationOptions::relocationPatience, OptionRange::atLeast(1)},
    {"maxOperations", &OptimizationOptions::maxOperations, OptionRange::atLeast(0)},
};
/// Throws InvalidInput naming the first member outside its range (kOptimizationOptionFields) and its value.
void validate(const OptimizationOptions& options);

struct OptimizationStats {
  double energyBefore = 0;
  double energyAfter = 0;
  int patchesBefore = 0;
  int patchesAfter = 0;
  int tJointsBefore = 0;
  int tJointsAfter = 0;
  int refinements = 0; ///< applied operations of each kind
  int extensions = 0;
  int relocations = 0;
  int evaluated = 0;   ///< trial evaluations (one per tried parameter value)
  int stale = 0;       ///< queued operations dropped because a face they act on changed
  int rejected = 0;    ///< chosen operations the full validation rejected (the trials' own checks let them pass)
  double maxAspect = 0; ///< largest patch aspect ratio after the optimization
  double maxError = 0;  ///< largest patch geometric error after it (0 if the error bound is off)
  double meanError = 0; ///< area-weighted mean patch error (0 if off)
  double maxPatchArea = 0; ///< the patch area bound applied (model units squared; 0: none), see patchAreaBound
  double longestPatch = 0; ///< longest patch side after it: its length in fine quads times their mean edge length
  double largestPatch = 0; ///< largest patch area after it: its fine quads times their mean area
  int targetRounds = 0;    ///< runs of the optimization that adjusted a target area bound (0: no target)
  double seconds = 0;
};

/// The optimized T-mesh with its statistics; `patchError` holds each patch's geometric error (empty if off).
struct OptimizationResult {
  TMesh tmesh;
  OptimizationStats stats;
  std::vector<double> patchError;
};

/// Rounds of the optimization that adjust a target area bound (areaIsTarget), the first one included.
inline constexpr int kTargetRounds = 6;

/// `options` with targetPatches turned into the target area bound surfaceArea / targetPatches (areaIsTarget set,
/// targetPatches 0); unchanged without targetPatches.
OptimizationOptions withTargetArea(const OptimizationOptions& options, double surfaceArea);

/// Geometric error of one patch (see the header comment), in units of `diagonal`.
double patchGeometricError(const QuadMesh& quads, const TMesh& tmesh, int patch, double diagonal);

/// Optimizes a valid T-mesh on its fine quad mesh (Section 5.3). The input is not modified.
/// Throws InvalidInput for bad options or a T-mesh that does not cover the quads, Cancelled if progress says so.
OptimizationResult optimizeTMesh(const QuadMesh& quads, const TMesh& initial, const OptimizationOptions& options = {},
                                 const ProgressCallback& progress = {});

} // namespace tmesh
