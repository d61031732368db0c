#pragma once
/// Smooth feature-aligned 4-symmetry cross-field on vertices, converted to a facet field.
/// Paper: Myles et al. 2010, Section 4 ("Field optimization"); solver after Knöppel, Crane, Pinkall, Schröder 2013,
/// "Globally optimal direction fields".
///
/// Vertex field. Each vertex has a tangent frame: the reference direction is its first outgoing halfedge (on a boundary
/// vertex, the boundary halfedge that has a face on its left), and the outgoing halfedges sit at *intrinsic* polar
/// angles phi: the corner angles accumulated counter-clockwise, scaled by 2 pi / (angle sum) (interior) or
/// pi / (angle sum) (boundary, so both boundary edges are at 0 and pi). Transport along halfedge i -> j is the rotation
/// r = phi_j(j -> i) + pi - phi_i(i -> j) (discrete Levi-Civita). The field is z_v = exp(4 i theta_v); the smoothest
/// field minimises sum_e w_e |z_j - exp(4 i r_ij) z_i|^2 (clamped cotangent weights) with feature vertices fixed
/// (Dirichlet: z = 4th power of the feature tangent) and a soft pull to the principal direction on salient vertices:
/// one sparse Hermitian solve (as a real symmetric 2x2-block system). A connected component with no constraint gets
/// the smallest eigenvector of the connection Laplacian (inverse power iteration on the same factorization).
///
/// Facet field. Each corner's field is carried into its face by the rotation that maps the corner's bisector in the
/// vertex frame to the bisector in the face plane; the face takes the angle of the average of cos/sin of 4 theta of its
/// three corners. Faces touching a feature edge (boundary included) get a direction exactly along that edge.
///
/// Singularities of the facet field (the ones the parametrization sees) sit at vertices; see
/// facetFieldQuarterIndices for the index definition, which satisfies Poincare-Hopf exactly (integer arithmetic on
/// rounded quarter indices, sum = 4 chi) on closed surfaces and surfaces with boundary.

#include "tmesh/features.h"
#include "tmesh/mesh.h"
#include "tmesh/options.h"

#include <vector>

namespace tmesh {

/// Defaults: the initialisers; ranges: kCrossFieldOptionFields below.
struct CrossFieldOptions {
  /// Weight (dimensionless) of the soft alignment to principal directions on salient vertices.
  double salientWeight = 1.0;
  /// Align hard to feature edges (1 field direction along the edge); when false, the alignment is soft: feature
  /// vertices are pulled with softFeatureWeight instead of fixed, and faceDir is not snapped to feature edges.
  bool hardFeatureAlignment = true;
  /// Weight (dimensionless) of the soft alignment on feature vertices when hardFeatureAlignment is false.
  double softFeatureWeight = 100.0;
  /// Inverse power iterations for a connected component without constraints.
  int eigenIterations = 30;
};

/// The range of every numeric CrossFieldOptions member.
inline constexpr OptionField<CrossFieldOptions> kCrossFieldOptionFields[] = {
    {"salientWeight", &CrossFieldOptions::salientWeight, OptionRange::atLeast(0)},
    {"softFeatureWeight", &CrossFieldOptions::softFeatureWeight, OptionRange::above(0)},
    {"eigenIterations", &CrossFieldOptions::eigenIterations, OptionRange::atLeast(1)},
};
/// Throws InvalidInput naming the first member outside its range (kCrossFieldOptionFields) and its value.
void validate(const CrossFieldOptions& options);

/// A singular vertex of the field.
struct Singularity {
  int vertex = -1;      ///< mesh vertex
  int quarterIndex = 0; ///< index * 4 (so +1 is index 1/4, a valence-3 corner of a quad mesh; -1 is valence 5)
};

/// The field. Angles are measured counter-clockwise around the normal.
struct CrossField {
  RowMatrixXd vertexFrameX;      ///< #V by 3: unit reference tangent at each vertex (projected outgoing edge)
  RowMatrixXd vertexNormal;      ///< #V by 3: unit vertex normal
  Eigen::VectorXd vertexAngle;   ///< #V: angle of one field direction from vertexFrameX (radians, intrinsic: in the
                                 ///<   scaled polar angles of the vertex, see the header comment)
  RowMatrixXd vertexDir;         ///< #V by 3: the field direction of vertexAngle as a unit tangent vector in 3D
  std::vector<int> edgeMatching; ///< #E: direction k at the from-vertex of halfedge(e, 0) matches k + m at its to-vertex
                                 ///<   (m in {0, 1, 2, 3}, directions k = theta + k pi / 2)
  RowMatrixXd faceDir;           ///< #F by 3: unit vector in the face plane, one of the four facet-field directions
                                 ///<   (the "u" target before combing); exactly along feature edges on faces touching one
  std::vector<char> vertexFixed; ///< #V: 1 where the vertex field was fixed by a feature (Dirichlet value)
  std::vector<int> faceFeatureEdge; ///< #F: feature edge faceDir was snapped to, or -1 (none on the face, or soft
                                    ///<   alignment)
  Eigen::VectorXi vertexQuarterIndex; ///< #V: facetFieldQuarterIndices(mesh, faceDir)
  std::vector<Singularity> singularities; ///< singular vertices of the facet field, sorted by vertex
  double indexSum = 0;           ///< sum of the indices (quarterIndex / 4); equals the Euler characteristic
  int unconstrainedComponents = 0; ///< connected components solved as an eigenproblem (no feature, no salient vertex)
  double smoothnessEnergy = 0;   ///< sum_e w_e |z_j - exp(4 i r_ij) z_i|^2 of the normalised vertex field
};

/// Computes the cross-field.
/// Throws InvalidInput for bad options or a Features struct whose sizes do not match the mesh.
CrossField computeCrossField(const Mesh& mesh, const Features& features, const CrossFieldOptions& options = {},
                             const ProgressCallback& progress = {});

/// Index * 4 of the facet field `faceDir` at every vertex (0 at regular vertices), from the rotation of the field
/// across the edges of the one-ring relative to parallel transport plus the angle defect. Boundary vertices use the
/// boundary-corrected index (turning of the boundary counted as in Poincare-Hopf for surfaces with boundary).
///
/// Definitions. Face frame: x along F(f,0) -> F(f,1), y = n x x. delta_e (interior edge, from face(halfedge(e,0)) to
/// the other face): field angle in the second face minus the first face's field angle carried across e by unfolding,
/// reduced modulo pi/2 into (-pi/4, pi/4]; crossing e the other way counts -delta_e. Interior vertex:
/// index = (K + sum of delta over the one-ring crossed counter-clockwise) / 2 pi, K = 2 pi - angle sum. Boundary
/// vertex: index = (pi - angle sum + sum of delta + a_in - a_out) / 2 pi, where a_b is the field angle relative to the
/// boundary edge b in its face, reduced into (-pi/4, pi/4], "in" is the first boundary edge counter-clockwise (the one
/// with a face on the left of the outgoing halfedge) and "out" the last. Every term is counted once per edge, so the
/// indices add up to chi = V - E + F (Gauss-Bonnet with geodesic curvature of the boundary).
/// @param[in] faceDir  #F by 3 tangent directions (any representative of the cross; need not be unit)
/// @return #V quarter indices; throws AlgorithmFailure if an index is not (numerically) a quarter-integer.
Eigen::VectorXi facetFieldQuarterIndices(const Mesh& mesh, const RowMatrixXd& faceDir);

} // namespace tmesh
