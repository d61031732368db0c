#pragma once
/// Singularity alignment (Myles, Pietroni, Kovacs, Zorin 2010, "Feature-aligned T-meshes", Section 6).
///
/// Separating lines that pass a nearby singularity at a short distance ("near misses") leave thin patches and
/// T-joints. On the fine quads of a first parametrization, the cell of each singularity is grown alone (the cell
/// expansion of Section 5.2, expandSingleCell) until every edge meets a singularity, a feature, the boundary or the
/// cell itself; the singularities on its boundary are adjacent to it. Each such pair (c1, c2) has a mismatch (the
/// parametric distance of c2 from the nearest separatrix of c1) and a distance (parametric L-infinity). A pair becomes
/// the constraint "c2 lies on that separatrix":
///
///   ( R p1 + t )_c = (p2)_c,
///
/// p1, p2 the parametric positions of the two cones in the charts at the ends of a path between them inside the cell,
/// R and t the rotation and the (unknown, integer) translations of the cut transitions the path crosses, composed in
/// order, c the component across the separatrix. The path runs through the centres of the quads of the rectangle
/// spanned by the pair (Proposition 1 of the paper: any path in the cell gives the same constraint). Filtering as in
/// the paper: pairs whose rectangle has an aspect ratio distance / mismatch below `minAspect` are dropped, one pair per
/// separatrix (the closest), none along a direction in which either cone has a feature. The parametrization is then
/// solved again with the constraints (solveWithConstraints), whose elimination drops the redundant ones.

#include "tmesh/errors.h"
#include "tmesh/features.h"
#include "tmesh/mesh.h"
#include "tmesh/options.h"
#include "tmesh/parametrization.h"
#include "tmesh/quad_mesh.h"

#include <string>
#include <vector>

namespace tmesh {

/// Defaults: the initialisers; ranges: kAlignmentOptionFields below.
struct AlignmentOptions {
  /// Run the alignment (a second parametrization solve with the constraints, and the fine quads again). On by
  /// default: on the shared meshes it removes patches and T-joints (fandisk 50 -> 40 patches, 49 -> 34 T-joints).
  bool enabled = true;
  /// Smallest aspect ratio distance / mismatch of the rectangle spanned by a pair for it to be aligned (the paper:
  /// 5-10; the larger, the less the field is bent). Pairs already aligned (mismatch 0) always qualify.
  double minAspect = 6.0;
  /// Drop a pair when either cone has a feature curve along the separatrix that would carry the other.
  bool respectFeatures = true;
  /// Solves with the constraints at most this many times: when a solve leaves flipped triangles or fold
  /// vertices, the misaligned pairs whose cones are nearest to them (in vertex rings) are dropped and it solves again
  /// (it stops early when a solve is worse than the one before).
  int maxSolves = 4;
};

/// The range of every numeric AlignmentOptions member.
inline constexpr OptionField<AlignmentOptions> kAlignmentOptionFields[] = {
    {"minAspect", &AlignmentOptions::minAspect, OptionRange::atLeast(1)},
    {"maxSolves", &AlignmentOptions::maxSolves, OptionRange::atLeast(1)},
};
/// Throws InvalidInput naming the first member outside its range (kAlignmentOptionFields) and its value.
void validate(const AlignmentOptions& options);

/// An edge (c1, c2) of the singularity adjacency graph: c2 lies on the boundary of the maximal cell of c1.
struct SingularPair {
  int from = -1;        ///< c1: mesh vertex (a cone of the parametrization)
  int to = -1;          ///< c2: mesh vertex
  int separatrix = -1;  ///< separatrix of c1 (index in the counter-clockwise sector order of its cell) nearest to c2
  int mismatch = 0;     ///< parametric distance of c2 from that separatrix (fine quads)
  int distance = 0;     ///< parametric L-infinity distance of c1 and c2
  bool selected = false;      ///< one of the alignment constraints
  std::string dropped;        ///< why not: "aspect", "feature", "farther" (a closer pair on the same separatrix),
                              ///<   "conflict" (dropped after a constrained solve folded next to its cones)
  ParamConstraint constraint; ///< (p2)_c - (R p1 + t)_c = 0; evaluates to +-mismatch on the parametrization it
                              ///<   was found on (checked)
};

struct AlignmentStats {
  int cones = 0;           ///< interior singular quad vertices whose cell was grown
  int pairs = 0;           ///< edges of the adjacency graph (with a traced path)
  int alignedBefore = 0;   ///< pairs (of all in the graph) with mismatch 0 on the first parametrization
  int selected = 0;        ///< constraints given to the second solve
  int droppedAspect = 0;   ///< pairs below minAspect
  int droppedFeature = 0;  ///< pairs along a feature direction of either cone
  int droppedFarther = 0;  ///< pairs behind a closer one on the same separatrix
  int traceFailures = 0;   ///< pairs whose path could not be traced or did not reproduce the quad grid (dropped)
  int droppedConflict = 0; ///< pairs dropped because the constrained solve folded next to them
  int solves = 0;          ///< constrained solves run
  int redundant = 0;       ///< selected constraints implied by the others (elimination; set by the second solve)
  int alignedAfter = 0;    ///< pairs (of all in the graph) with mismatch 0 on the result (the selected ones all are
                           ///<   if applied; alignedBefore if the first parametrization stays)
  bool applied = false;    ///< the second solve replaced the first
  double seconds = 0;
};

/// The adjacency graph and the chosen constraints.
struct SingularityAlignment {
  std::vector<SingularPair> pairs;
  AlignmentStats stats;
  std::vector<std::string> warnings;
  /// The constraints of the selected pairs, in the order of `pairs`.
  std::vector<ParamConstraint> constraints() const;
};

/// Builds the singularity adjacency graph on the fine quads extracted from `param` and chooses the constraints.
/// Throws InvalidInput if the quad mesh has no adjacency or the options are out of range.
SingularityAlignment findSingularityAlignment(const Mesh& mesh, const Parametrization& param, const QuadMesh& quads,
                                              const AlignmentOptions& options = {});

/// Value of a constraint (sum of its terms) on a parametrization: the corner (u, v) and the edge translations.
double evaluateConstraint(const Parametrization& param, const ParamConstraint& constraint);

} // namespace tmesh
