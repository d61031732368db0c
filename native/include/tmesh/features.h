#pragma once
/// Feature detection: sharp edges, curvature (shape operator) and salient ridge/valley vertices.
/// Paper: Myles et al. 2010, "Feature-aligned T-meshes", Section 4 ("Salient feature detection"),
/// after Ohtake, Belyaev, Seidel 2004 ("Ridge-valley lines on meshes via implicit surface fitting").
///
/// Curvature: per-vertex normal-cycle tensor (Cohen-Steiner and Morvan 2003): the sum over edges of the signed
/// dihedral angle times the edge length times the edge direction's outer product, divided by the vertex area,
/// smoothed over rings of neighbours that are not separated by a feature edge, and on fine meshes further, to a fixed
/// fraction of the bounding diagonal (FeatureOptions::curvatureRadius). Feature edges are left out of the
/// tensor (they are constrained directly), so curvature describes the smooth patches between them.
/// Everything here is invariant under rigid motions and uniform scaling (curvatures scale as 1 / length).
///
/// Ridges (valleys): vertices where the maximal (minus the minimal) curvature is dominant (anisotropic), not
/// negligible, and a local maximum across the ridge, i.e. along its own principal direction. Ridge vertices of the
/// same kind joined by mesh edges form ridge lines; a line's strength is the integral of the dominant curvature along
/// it (dimensionless, as in Ohtake et al.). Vertices of lines stronger than `ridgeThreshold` are salient.

#include "tmesh/errors.h"
#include "tmesh/mesh.h"
#include "tmesh/options.h"

#include <vector>

namespace tmesh {

/// Defaults: the initialisers; ranges: kFeatureOptionFields below.
struct FeatureOptions {
  /// Dihedral angle in degrees: interior edges bending more than this are sharp feature edges.
  double sharpAngleDegrees = kDefaultSharpAngleDegrees;
  /// Whether sharp and user-marked edges are feature curves at all (off: boundaries and salient ridges only). The
  /// pipeline's last resort turns it off, and the ridges too, when no parametrization with them is fold-free.
  bool featureCurves = true;
  /// Ridge strength threshold (dimensionless, scale-independent); vertices on ridges/valleys stronger than this are
  /// salient. 0 disables salient detection.
  double ridgeThreshold = 1.0;
  /// Rings of neighbours used to smooth the curvature tensor.
  int curvatureSmoothingRings = 2;
  /// Smallest geometric scale of the curvature, as a fraction of the bounding diagonal (0: rings only). Where
  /// the rings above reach less far, i.e. (rings + 1) * mean edge length < radius (finely tessellated meshes), the
  /// tensor is smoothed further by a screened Poisson solve of length sqrt(radius^2 - reach^2), so that curvature and
  /// ridges measure the surface at the same scale at every resolution: the creases between the facets of a coarse
  /// mesh that was subdivided are not ridges. 0.025 is below the rings' reach on the shared meshes (mean edge length
  /// 1-5% of the diagonal), which the rings alone handle unchanged.
  double curvatureRadius = 0.025;
  /// Connected sets of sharp (dihedral-detected) edges with fewer edges than this are dropped as noise;
  /// user-marked and boundary edges are always kept. 1 keeps every sharp edge.
  int minSharpComponentEdges = 4;
  /// Dihedral contrast (dimensionless): a connected set of sharp (dihedral-detected) edges is a feature curve only
  /// where the surface bends along it at least this many times more than around it, i.e. the mean dihedral angle of
  /// its edges over the mean dihedral angle of the other interior edges at its vertices. CAD edges bend 45-90 degrees
  /// between faces that bend 0.5-7 degrees per edge (contrast 6-170: median 14-120 per mesh); the "sharp" creases of
  /// organic models and scans bend 35-75 degrees in a surface that bends 9-16 degrees per edge around them
  /// (contrast 2-9: median 3-4.5 per mesh), so they are curvature, not features. 0 keeps every set; user-marked and
  /// boundary edges are always kept.
  double minSharpContrast = 5.0;
  /// Turning angle in degrees: a vertex with exactly two feature edges is a feature corner when the chain
  /// turns by more than this there.
  double cornerAngleDegrees = 30.0;
  /// Anisotropy (dimensionless): a ridge vertex needs |dominant curvature| >= this * |other curvature|.
  double salientAnisotropy = 2.0;
  /// Minimal bending per edge (radians): a ridge vertex needs |dominant curvature| * mean edge length >= this,
  /// which leaves (numerically) flat regions out.
  double salientMinBending = 1e-3;
};

/// The range of every numeric FeatureOptions member.
inline constexpr OptionField<FeatureOptions> kFeatureOptionFields[] = {
    {"sharpAngleDegrees", &FeatureOptions::sharpAngleDegrees, kSharpAngleRange},
    {"ridgeThreshold", &FeatureOptions::ridgeThreshold, OptionRange::atLeast(0).withZero("off")},
    {"curvatureSmoothingRings", &FeatureOptions::curvatureSmoothingRings, OptionRange::atLeast(0)},
    {"curvatureRadius", &FeatureOptions::curvatureRadius, OptionRange::atLeast(0).withZero("rings only")},
    {"minSharpComponentEdges", &FeatureOptions::minSharpComponentEdges, OptionRange::atLeast(1)},
    {"minSharpContrast", &FeatureOptions::minSharpContrast, OptionRange::atLeast(0).withZero("keep every set")},
    {"cornerAngleDegrees", &FeatureOptions::cornerAngleDegrees, OptionRange::closed(0, 180)},
    {"salientAnisotropy", &FeatureOptions::salientAnisotropy, OptionRange::atLeast(1)},
    {"salientMinBending", &FeatureOptions::salientMinBending, OptionRange::atLeast(0)},
};
/// Throws InvalidInput naming the first member outside its range (kFeatureOptionFields) and its value.
void validate(const FeatureOptions& options);

/// Result of feature detection.
struct Features {
  std::vector<char> isFeatureEdge;   ///< #E: 1 for hard feature edges (sharp, user-marked) and boundary edges
  std::vector<int> featureEdges;     ///< indices of the interior hard feature edges (boundary edges not listed)
  std::vector<char> isFeatureCorner; ///< #V: chains meet at an angle, or a chain ends here
  std::vector<int> featureDegree;    ///< #V: number of incident feature edges (boundary edges included)
  RowMatrixXd principalMin;          ///< #V by 3: unit direction of minimal curvature (tangent)
  RowMatrixXd principalMax;          ///< #V by 3: unit direction of maximal curvature (tangent)
  Eigen::VectorXd curvatureMin;      ///< #V: minimal principal curvature (1 / length; > 0 convex for outward normals)
  Eigen::VectorXd curvatureMax;      ///< #V: maximal principal curvature (1 / length)
  RowMatrixXd vertexNormal;          ///< #V by 3: unit angle-weighted vertex normal used for the curvature frame
  std::vector<char> isSalient;       ///< #V: principal direction here constrains the field
  std::vector<char> ridgeType;       ///< #V: 1 ridge vertex, -1 valley vertex, 0 neither (before strength threshold)
  Eigen::VectorXd ridgeStrength;     ///< #V: strength of the ridge/valley line through the vertex (0 if none)
  RowMatrixXd salientDirection;      ///< #V by 3: on salient vertices, the principal direction the field follows
                                     ///<   (across the ridge/valley); zero rows elsewhere
  double curvatureSmoothingLength = 0; ///< length of the fixed-scale smoothing (curvatureRadius; 0 if not needed)
  int sharpEdgeCount = 0;            ///< interior edges detected by the dihedral angle (after dropping small sets)
  int droppedSharpEdges = 0;         ///< sharp edges dropped in sets smaller than minSharpComponentEdges
  int lowContrastSharpEdges = 0;     ///< sharp edges dropped in sets of a contrast below minSharpContrast
  int userEdgeCount = 0;             ///< user-marked edges (distinct) that were not already sharp or boundary
};

/// The interior edges whose dihedral angle makes them sharp but that detectFeatures drops (sets smaller than
/// minSharpComponentEdges or of a contrast below minSharpContrast): #E flags. (The remeshing of a copy keeps every
/// sharp edge in place and passes these on as Mesh::lowContrastCreases.)
std::vector<char> lowContrastSharpEdges(const Mesh& mesh, const FeatureOptions& options = {});

/// Detects features.
/// @param[in] userFeatureEdges  #K by 2 vertex pairs (mesh vertex indices) the user marked as hard features
///                              (Blender's sharp edges / seams / creases); pairs that are not mesh edges are rejected.
/// Throws InvalidInput for out-of-range options and for user pairs that are not mesh edges (naming the pair).
Features detectFeatures(const Mesh& mesh, const FeatureOptions& options = {},
                        const RowMatrixXi& userFeatureEdges = RowMatrixXi(0, 2), const ProgressCallback& progress = {});

} // namespace tmesh
