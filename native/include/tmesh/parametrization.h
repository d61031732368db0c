#pragma once
/// Cut graph and seamless global parametrization with modest rounding and stiffening.
/// Paper: Myles et al. 2010, Section 4 (energy (1), transitions, rounding, stiffening); after Bommes, Zimmer,
/// Kobbelt 2009 ("Mixed-integer quadrangulation") and Kaelberer, Nieser, Polthier 2007 ("QuadCover"); the local
/// flip repair uses the untangling energy of Garanzha et al. 2021 ("Foldover-free maps in 50 lines of code").
///
/// (Interface fixed by the foundation; the parametrization stage fills in the implementation and may add options.)

#include "tmesh/cross_field.h"
#include "tmesh/features.h"
#include "tmesh/mesh.h"
#include "tmesh/options.h"

#include <array>
#include <string>
#include <vector>

namespace tmesh {

/// Defaults: the initialisers; ranges: kParametrizationOptionFields below.
struct ParametrizationOptions {
  /// One parametric unit (= one fine quad) in multiples of the mean edge length.
  double unitInEdgeLengths = 1.0;
  /// Maximal number of stiffening iterations.
  int maxStiffeningIterations = 20;
  /// Stiffening stops early after this many iterations without fewer bad triangles than the best so far.
  int stiffeningPatience = 3;
  /// Past the first large drops the counts of flipped / degenerate triangles fall by a triangle or two per
  /// factorization (holes3 subdivided to 754k: 74, 43, 17, 17, 15, 14, 14, 10, 14, 12, 12). When
  /// plateauRepairPatience iterations in a row did not remove this fraction of the count at the last one that
  /// did (and at least one triangle), the local repair is tried once on the best map so far; if it ends clean,
  /// stiffening stops there. Otherwise stiffening goes on exactly as without the trial. 0: no trial.
  double stiffeningMinGain = 0.25;
  /// Iterations without that gain before the trial. 2: holes3 at 754k (Z-ordered) 74, 38, 12, 16, 14 -> trial
  /// and 65, 34, 18, 17, 18 -> trial in the alignment's solve (10 solves at 3), the same layout as at 3; at 1 the
  /// trial on the 17 left after 74, 43, 17, 17 (original order) ended clean but with a fold vertex, and the fold
  /// moves cost a second solve.
  int plateauRepairPatience = 2;
  /// The trial of stiffeningMinGain runs only when the best map so far has at most this many flipped / degenerate
  /// triangles: the repair is local and clears a few dozen scattered ones (holes3 at 754k: 14, rockerarm: 14,
  /// casting: 20), while on maps with hundreds (rockerarm's and casting's first attempts: 83-210) it fails after its
  /// whole budget (~1 s each there).
  int plateauRepairMaxBad = 32;
  /// ... and only on rounded systems of at least this many unknowns (default: where the sparse solver switches
  /// to CHOLMOD's supernodal factorization): a trial saves factorizations where one costs more than a repair (754k:
  /// 1.4 s against ~0.5 s); on small systems (every shared mesh) a factorization costs 0.01-0.1 s, and trials that
  /// fail on configurations the integers lock would only add time (rockerarm 15 -> 17 s with the same result).
  int plateauRepairMinUnknowns = 100000;
  /// Growth of the per-triangle weight per stiffening iteration, per unit of distortion (dimensionless).
  double stiffeningRate = 1.0;
  /// A triangle is degenerate when its parametric area is below this fraction of its target area
  /// (h^2 * surface area). The default keeps triangles well above a 2^-20 quantization of (u, v).
  double minAreaRatio = 1e-4;
  /// Feature and boundary edges are put on iso-lines when the field follows them; an edge deviating from the
  /// nearest field direction by more than this (degrees) is left free (the field did not align to it, and
  /// forcing it would collapse triangles).
  double maxFeatureDeviationDegrees = 15.0;
  /// Release one edge of every feature curve that folds onto itself in the unrounded solution (see foldedFeatureEdges).
  /// (Experimental: on casting.obj it made things worse, so it is off by default.)
  bool releaseFoldedFeatures = false;
  /// When flips or degenerate triangles survive stiffening and the repair, release the feature / boundary iso-line
  /// constraints of the edges touching them (edges with an endpoint within releaseRings vertex rings of a bad
  /// triangle) and solve again, up to this many times; the result with the fewest bad triangles is kept.
  /// The integers then cannot force a collapse there (e.g. two feature branches leaving a corner in the same
  /// parametric direction); the released edges are no longer exactly on iso-lines.
  int maxReleasePasses = 4;
  /// Vertex rings around bad triangles and fold vertices whose feature edges a release pass frees (doubles with
  /// every pass).
  int releaseRings = 1;
  /// Merge singularities of the field that are one edge apart (a +-1/4 dipole cancels, two -1/4 become one -1/2)
  /// and cancel dipoles two edges apart, by changing the matchings between them: such pairs cannot sit at distinct
  /// integer points without folding the map. Paths avoid feature and boundary edges.
  bool mergeCloseSingularities = true;
  /// Move +-1/4 cones onto nearby feature curves. First solves: every such cone that a path (through non-feature edges
  /// and regular vertices, fewest edges first) of at most coneFeatureDistance, then half of it (skipped when that
  /// moves the same cones), joins to a feature curve is moved along it onto the curve, without release passes; the
  /// first clean result (integral, no flips, no fold vertices) is final. Otherwise the cones stay where the field put
  /// them and the fallbacks run, among them a solve with only the cones one edge from a curve moved onto it; the best
  /// result of all is kept. (A feature iso-line pulls a nearby cone out of its one-ring in the least-squares map, even
  /// before rounding, and the ring folds into a 90-degree cone next to a 720-degree vertex.)
  bool moveConesOntoFeatures = true;
  /// Length bound of those paths, as a fraction of the bounding-box diagonal (0 = only the one-edge fallback).
  double coneFeatureDistance = 0.2;
  /// Fold vertices left after that: a cone realized with 90 degrees next to a vertex of 720 degrees is moved onto that
  /// neighbour and everything is solved again, up to this many times; kept only when it has fewer folds.
  int maxFoldMovePasses = 2;
  /// Fold vertices left after the repair (a cone realized with its angle off by whole turns, all triangles positive):
  /// the disk around each such cone is laid out again without the branch point, in the smallest of 2..unfoldRings
  /// vertex rings whose boundary winds around the cone by its cone angle, and smoothed by the untangler; kept when it
  /// leaves fewer bad triangles, or as many and fewer fold vertices (0 or 1 = off).
  int unfoldRings = 6;
  /// Run the local injectivity repair on flips / degenerate triangles that stiffening leaves.
  bool localRepair = true;
  /// Rings of triangles around each bad triangle that the local repair may move.
  int repairRings = 3;
  /// Maximal number of outer (epsilon) iterations of the local repair, over all its attempts, per 50 000 triangles
  /// (at least this many). The same geometry at a finer resolution spreads its flips over more triangles: fandisk
  /// subdivided twice (231k) needs 59 iterations and is clean in one solve with them, not with 50.
  int maxRepairIterations = 50;
  /// Bound on the param stage's flip repair, in evaluations of the whole mesh's untangling energy (triangles
  /// evaluated / the mesh's triangles, a mesh under kRepairWorkTriangles counting as that many: its repair regions
  /// are the whole mesh, and the iterations bound their time, not the size), summed over every attempt of the stage
  /// (finer grids, the solve without features). Once spent with a folded map in hand whose fine quads close over its
  /// flips, that map is kept as when it leaves out little (kMaxLeftOutShare): one more solve on a finer grid, no
  /// further chain, no solve without features (a remeshed copy still runs, with its own budget). Bounds the stage's
  /// time, linearly in the triangles, on meshes that no attempt makes fold-free (0: no bound).
  double maxRepairWork = 20000;
};

/// The range of every numeric ParametrizationOptions member.
inline constexpr OptionField<ParametrizationOptions> kParametrizationOptionFields[] = {
    {"unitInEdgeLengths", &ParametrizationOptions::unitInEdgeLengths, OptionRange::above(0)},
    {"maxStiffeningIterations", &ParametrizationOptions::maxStiffeningIterations, OptionRange::atLeast(0)},
    {"stiffeningPatience", &ParametrizationOptions::stiffeningPatience, OptionRange::atLeast(1)},
    {"stiffeningMinGain", &ParametrizationOptions::stiffeningMinGain, OptionRange::closedOpen(0, 1).withZero("off")},
    {"plateauRepairPatience", &ParametrizationOptions::plateauRepairPatience, OptionRange::atLeast(1)},
    {"plateauRepairMaxBad", &ParametrizationOptions::plateauRepairMaxBad, OptionRange::atLeast(0)},
    {"plateauRepairMinUnknowns", &ParametrizationOptions::plateauRepairMinUnknowns, OptionRange::atLeast(0)},
    {"stiffeningRate", &ParametrizationOptions::stiffeningRate, OptionRange::atLeast(0)},
    {"minAreaRatio", &ParametrizationOptions::minAreaRatio, OptionRange::open(0, 1)},
    {"maxFeatureDeviationDegrees", &ParametrizationOptions::maxFeatureDeviationDegrees, OptionRange::closed(0, 45)},
    {"maxReleasePasses", &ParametrizationOptions::maxReleasePasses, OptionRange::closed(0, 5)},
    {"releaseRings", &ParametrizationOptions::releaseRings, OptionRange::atLeast(0)},
    {"coneFeatureDistance", &ParametrizationOptions::coneFeatureDistance, OptionRange::atLeast(0)},
    {"maxFoldMovePasses", &ParametrizationOptions::maxFoldMovePasses, OptionRange::closed(0, 5)},
    {"unfoldRings", &ParametrizationOptions::unfoldRings, OptionRange::closed(0, 12).withZero("off")},
    {"repairRings", &ParametrizationOptions::repairRings, OptionRange::atLeast(1)},
    {"maxRepairIterations", &ParametrizationOptions::maxRepairIterations, OptionRange::atLeast(1)},
    {"maxRepairWork", &ParametrizationOptions::maxRepairWork, OptionRange::atLeast(0).withZero("no bound")},
};
/// Throws InvalidInput naming the first member outside its range (kParametrizationOptionFields) and its value.
void validate(const ParametrizationOptions& options);

/// A term of a linear constraint on the parametrization's unknowns: `coefficient` times component `component` (0 = u,
/// 1 = v) of either the (u, v) of corner `corner` (row 3 f + k of Parametrization::uv; corners joined across edges that
/// are neither cut nor boundary share one unknown) or, if corner < 0, the translation of cut edge `edge`.
struct ParamTerm {
  int corner = -1;
  int edge = -1;
  int component = 0;
  double coefficient = 0;
};
/// A homogeneous linear constraint: the sum of its terms is 0 (singularity alignment, Section 6).
using ParamConstraint = std::vector<ParamTerm>;

/// How a result was solved (the cone placement of the attempt that was kept), so that a later solve with extra
/// constraints can repeat it on the same cut graph, matchings and combing.
struct ParametrizationSetup {
  double onto = 0;                          ///< cone-to-feature move distance (< 0: one-edge moves only)
  std::vector<std::array<int, 2>> moves;    ///< fold moves (cone, neighbour)
  bool mergeCloseSingularities = true;
  int maxReleasePasses = 0;
};

/// The parametrization. Transition convention: for edge e with halfedges h0 = halfedge(e, 0) in face A and
/// h1 = halfedge(e, 1) in face B, the corner coordinates of either endpoint p satisfy
/// uv_B(p) = R^rotation[e] * uv_A(p) + translation[e], R the counter-clockwise rotation by 90 degrees.
/// Off the cut rotation = 0 and translation = 0. Boundary edges have rotation 0 and translation 0.
/// Orientation: the map is orientation-preserving, i.e. a triangle with counter-clockwise corners (outward normal)
/// has positive signed area in (u, v).
/// One solve of computeParametrization's chain of cone placements (see its comments in the .cpp), for diagnostics.
/// The triangle count below which the repair's work (ParametrizationAttempt::repairWork) is counted as on a mesh of
/// this many triangles (the scale of maxRepairIterations too).
inline constexpr int kRepairWorkTriangles = 50000;

struct ParametrizationAttempt {
  std::string name;             ///< "moved <distance>", "plain", "unmerged", "onto" or "fold moves <n>"
  int passes = 0;               ///< solves run (1 + release passes)
  int continuousFlips = 0;      ///< flipped / degenerate triangles of the unrounded solve (first pass)
  int flipsAfterRounding = 0;   ///< flipped / degenerate triangles of the first rounded solve (first pass)
  int flipsBeforeRepair = 0;    ///< flipped triangles after stiffening, before the repair (kept pass)
  int stiffeningIterations = 0; ///< stiffening iterations (kept pass)
  std::vector<int> iterationBadTriangles; ///< flipped + degenerate triangles after each solve (kept pass)
  bool repairedAtPlateau = false; ///< stiffening stopped at a plateau, repaired clean (kept pass; stiffeningMinGain)
  int flippedTriangles = 0;     ///< flipped triangles of the attempt's result
  int degenerateTriangles = 0;  ///< degenerate triangles of the attempt's result
  int angleDefectVertices = 0;  ///< fold vertices of the attempt's result
  double seconds = 0;           ///< wall time of the attempt
  double repairWork = 0;        ///< the local repair's work: triangles its energy evaluated / kRepairWorkTriangles
                                ///<   or the mesh's triangles if more (see ParametrizationOptions::maxRepairWork)
  bool speculative = false;     ///< solved on a second core beside the chain's previous solve (same result)
};

struct Parametrization {
  RowMatrixXd uv;                  ///< #F*3 by 2: (u, v) of corner k of face f at row 3 f + k, in parametric units
  std::vector<char> isCutEdge;     ///< #E: 1 on the cut graph (interior edges only; the cut mesh is a disk)
  std::vector<int> edgeRotation;   ///< #E: k in {0, 1, 2, 3}
  RowMatrixXd edgeTranslation;     ///< #E by 2: integer-valued translations
  std::vector<std::array<int, 2>> singularityMerges; ///< (kept, removed) field singularities merged or cancelled
                                   ///<   (mergeCloseSingularities): the removed one's index moved onto the kept one
  std::vector<int> singularVertices; ///< mesh vertices that are cone points of the parametrization (interior
                                     ///<   vertices with non-zero field index; all at integer (u, v)), sorted
  double scale = 1;                ///< h: parametric units per unit of surface length
  int stiffeningIterations = 0;    ///< iterations run
  int flippedTriangles = 0;        ///< triangles with non-positive parametric area in the result
  std::vector<double> iterationSeconds; ///< time of each solve (initial + each stiffening iteration)
  std::vector<int> iterationBadTriangles; ///< flipped + degenerate triangles after each of those solves
  std::vector<int> eliminationOrder; ///< systems of supernodal size: the variables (wedge components, then cut-edge
                                     ///<   translations) in the order the sparse factorization eliminated them;
                                     ///<   solveWithConstraints starts from it instead of ordering anew (else empty)
  double eliminationFactorEntries = 0; ///< entries of the continuous system's factor in that order (supernodal sizes;
                                       ///<   solveWithConstraints orders anew when its factor would exceed 1.25x)

  // ---- diagnostics added by the parametrization stage ----
  std::vector<int> faceCombing;    ///< #F: the combed u direction of face f is CrossField::faceDir rotated by
                                   ///<   faceCombing[f] * 90 degrees counter-clockwise around the face normal
  Eigen::VectorXi vertexQuarterIndex; ///< #V: index * 4 of the facet field at interior vertices (0 on the boundary)
  int cutEdges = 0;                ///< number of cut edges
  int cutSegments = 0;             ///< chains of cut edges between cut-graph nodes (singular, boundary or branching)
  int freeTranslations = 0;        ///< independent (complex) translations left after eliminating all constraints
  int unalignedFeatureEdges = 0;   ///< feature / boundary edges left off the iso-lines (see maxFeatureDeviationDegrees)
  int foldedFeatureEdges = 0;      ///< feature edges released because their curve folded onto itself (see the .cpp)
  int releasedFeatureEdges = 0;   ///< feature / boundary edges released around surviving flips (maxReleasePasses)
  int releasePasses = 0;           ///< re-solves run after releasing feature edges
  int releasedBoundaryEdges = 0;   ///< of the released edges, the boundary ones (their cells become holes)
  bool conesMovedOntoFeatures = false; ///< cones were moved onto feature curves in the result (moveConesOntoFeatures)
  std::vector<std::array<int, 2>> featureConeMoves; ///< (feature vertex, cone): the field cone's index moved onto
                                   ///<   that vertex of a feature curve (moveConesOntoFeatures); applied before the merges
  int foldMoves = 0;               ///< cones moved onto a fold neighbour (maxFoldMovePasses) in the result
  std::vector<char> isReleasedFeatureEdge; ///< #E: 1 on feature / boundary edges released from their iso-line
                                           ///<   (around flips, or by releaseFoldedFeatures); 0 elsewhere
  int roundingConflicts = 0;       ///< integer variables rounded away from the nearest integer to avoid a collapse
  int flipsBeforeRepair = 0;       ///< flipped triangles after the last stiffening iteration, before the repair
  int degenerateBeforeRepair = 0;  ///< degenerate (area ratio < minAreaRatio, positive) triangles before the repair
  int degenerateTriangles = 0;     ///< degenerate (but not flipped) triangles in the result
  int angleDefectVertices = 0;     ///< interior vertices whose parametric angle sum is not their cone angle
                                   ///<   (4 - quarter index) * 90 degrees: folds that no flipped triangle shows
  int offGridBranchVertices = 0;   ///< vertices the quad extraction cannot pass "straight on" (folds of 720 degrees,
                                   ///<   boundary vertices of 360 degrees or more) that are not at integer (u, v):
                                   ///<   their grid cells become holes (see offGridBranchVertices)
  int snappedBranchVertices = 0;   ///< such boundary vertices put on integer (u, v) by a further pass of the attempt
  int repairIterations = 0;        ///< outer iterations of the local repair (0 if it did not run)
  bool repairedAtPlateau = false;  ///< the repair tried when the counts stopped falling by stiffeningMinGain made the
                                   ///<   map clean, and stiffening stopped there (see stiffeningMinGain)
  int unfoldedCones = 0;           ///< fold cones whose disk was laid out again (unfoldRings)
  double repairSeconds = 0;        ///< wall time of the local repair
  double integerResidual = 0;      ///< max distance to the nearest integer of: translations, singular vertex
                                   ///<   coordinates and feature / boundary iso-values
  double featureResidual = 0;      ///< max |difference| of the constant coordinate along feature / boundary edges
  double continuousEnergy = 0;     ///< energy (1) / (h^2 * area) of the unrounded solution (0 = perfectly aligned)
  double finalEnergy = 0;          ///< same for the result (unit weights)
  double totalSeconds = 0;         ///< wall time of computeParametrization
  double repairWork = 0;           ///< the repairWork of every attempt solved for this result (kept or not)
  std::vector<std::string> warnings; ///< non-fatal problems (remaining flips, non-integral values, ...)
  std::vector<ParametrizationAttempt> attempts; ///< every solve of the chain in the order run (the result is one)
  ParametrizationSetup setup;      ///< how the result was solved (see solveWithConstraints)
  int extraConstraints = 0;        ///< extra constraints given to solveWithConstraints (0 for computeParametrization)
  int redundantConstraints = 0;    ///< of those, the ones implied by the others and the seams / feature iso-lines
};

/// Computes the cut graph, combs the field and solves energy (1) with integer translations, singularities and
/// feature iso-values, then stiffens and repairs until no triangle is flipped.
/// @param[in] field  faceDir (#F by 3) is used; the singular vertices are recomputed from it
Parametrization computeParametrization(const Mesh& mesh, const Features& features, const CrossField& field,
                                       const ParametrizationOptions& options = {},
                                       const ProgressCallback& progress = {});

/// Solves again with the setup of `previous` (same cut graph, matchings, combing and cone placement, the same feature
/// edges released from their iso-lines) and the extra homogeneous constraints added to the seams and feature
/// iso-lines; redundant ones are dropped by the elimination (counted in redundantConstraints). Rounding, stiffening
/// and the repairs are redone (no further release passes); `attempts` has the one solve, named "constrained".
/// Throws InvalidInput if a constraint names a corner out of range or an edge that is not on the cut, and
/// AlgorithmFailure if the cut graph cannot be rebuilt as it was.
Parametrization solveWithConstraints(const Mesh& mesh, const Features& features, const CrossField& field,
                                     const ParametrizationOptions& options, const Parametrization& previous,
                                     const std::vector<ParamConstraint>& constraints,
                                     const ProgressCallback& progress = {});

/// Solves again with the cone placement of `previous` (its setup: cones moved onto features or not, fold moves,
/// merges) at `options`' unit, with release passes from scratch: the finer grid of a chain that ended flipped
/// repeats its best attempt first (one solve in `attempts`, named "finer grid"). Where that is not fold-free (integral
/// and without flipped or degenerate triangles) and `wholeChain`, computeParametrization runs at this unit too and the
/// better of the two is returned (the chain on a tie).
Parametrization solveAgainOnFinerGrid(const Mesh& mesh, const Features& features, const CrossField& field,
                                      const ParametrizationOptions& options, const Parametrization& previous,
                                      const ProgressCallback& progress = {}, bool wholeChain = true);

/// Max over interior edges of |uv_B - (R uv_A + t)| relative to the parametric extent (seamlessness residual).
double seamResidual(const Mesh& mesh, const Parametrization& param);

/// Number of triangles whose parametric signed area is <= 0.
int countFlippedTriangles(const Mesh& mesh, const RowMatrixXd& uv);

/// The triangles counted by countFlippedTriangles, in increasing order.
std::vector<int> flippedTriangles(const Mesh& mesh, const RowMatrixXd& uv);

/// Interior vertices whose parametric angle sum (over their corners in uv) differs from the cone angle
/// (4 - quarterIndex[v]) * 90 degrees by whole turns: branch points of a map whose triangles may all be positive
/// (a locally injective map has none). In increasing order.
std::vector<int> angleDefectVertices(const Mesh& mesh, const RowMatrixXd& uv, const Eigen::VectorXi& quarterIndex);

/// Vertices around which the fine quads have no regular "straight on" and that are not at integer (u, v), so that the
/// quad extraction leaves their grid cells as holes: interior vertices of trivial holonomy (quarterIndex 0) folded to
/// a parametric angle of 720 degrees, and boundary vertices whose parametric angle is 360 degrees or more (the
/// boundary runs out along an iso-line and back). In increasing order.
std::vector<int> offGridBranchVertices(const Mesh& mesh, const RowMatrixXd& uv, const Eigen::VectorXi& quarterIndex);

} // namespace tmesh
