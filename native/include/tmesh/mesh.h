#pragma once
/// Input mesh: validation, repair and the half-edge structure every stage works on.
///
/// Conventions (used by all stages):
///  - `Mesh::V` is #V by 3, `Mesh::F` is #F by 3 with counter-clockwise corners (outward normal by the right-hand rule).
///  - OpenMesh's vertex i is row i of V and its face f is row f of F, with the same corner order up to rotation.
///    Corner k of face f is the pair (f, F(f, k)); per-corner arrays are indexed 3 * f + k.
///  - Edge indices are OpenMesh edge indices (`mesh.om.edge_handle(h).idx()`).
///  - `vertexOrigin` / `faceOrigin` map back to the caller's arrays (repair may merge, drop or re-index elements, and
///    large meshes are re-indexed for locality: MeshOptions::reorderMinTriangles).

#include "tmesh/eigen.h"
#include "tmesh/options.h"

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>

#include <array>
#include <string>
#include <vector>

namespace tmesh {

struct MeshTraits : public OpenMesh::DefaultTraitsDouble {
  VertexAttributes(OpenMesh::Attributes::Status);
  HalfedgeAttributes(OpenMesh::Attributes::PrevHalfedge | OpenMesh::Attributes::Status);
  EdgeAttributes(OpenMesh::Attributes::Status);
  FaceAttributes(OpenMesh::Attributes::Status);
};
using TriMesh = OpenMesh::TriMesh_ArrayKernelT<MeshTraits>;

/// How validation treats problems that can be repaired on a copy of the input.
enum class RepairPolicy {
  Repair, ///< repair a copy and add a warning (default)
  Reject  ///< throw InvalidInput naming the first offending element
};

enum class RemeshPolicy {
  Auto,   ///< remesh a copy of a mesh of poorly shaped triangles, or of one whose own layout fails (default)
  Always, ///< remesh a copy of every mesh
  Never   ///< lay out the caller's triangles (refined only where MeshOptions::minTriangles asks)
};

/// "auto", "always", "never" (the names the CLI, the Python module and the add-on use).
const char* remeshPolicyName(RemeshPolicy policy);
/// The policy of a name remeshPolicyName gives; InvalidInput naming the choices for any other.
RemeshPolicy parseRemeshPolicy(const std::string& name);

/// Default dihedral angle (degrees) above which an edge is sharp: MeshOptions (statistics) and FeatureOptions
/// (features) share it, as the front ends set both from one setting.
inline constexpr double kDefaultSharpAngleDegrees = 35.0;
/// The valid sharp angles (degrees), of both.
inline constexpr OptionRange kSharpAngleRange = OptionRange::open(0, 180);

/// Defaults: the initialisers; ranges: kMeshOptionFields below.
struct MeshOptions {
  /// Degenerate (zero-area) triangles, duplicate vertices, duplicate faces and unreferenced vertices.
  RepairPolicy repair = RepairPolicy::Repair;
  /// Vertices at exactly the same position are merged into the first (with RepairPolicy::Repair), except where that
  /// would make a non-manifold vertex. Off for arrays that are already a repaired mesh (a loose part, a refined
  /// copy): the copies a split made stay apart.
  bool mergeDuplicateVertices = true;
  /// Relative area below which a triangle counts as degenerate: area < degenerateAreaTolerance * (mean edge length)^2.
  double degenerateAreaTolerance = 1e-12;
  /// Dihedral angle (degrees) above which an edge counts as sharp in the mesh statistics.
  double sharpAngleDegrees = kDefaultSharpAngleDegrees;
  /// Meshes with at least this many triangles (after repair) are re-indexed into an order of their geometry alone:
  /// triangles along a Z-order curve through their centroids (ties by position), each triangle's corners from its
  /// lowest one, vertices in the order the triangles first use them (vertexOrigin / faceOrigin map back). The same
  /// surface then gives the same layout whatever the order of the caller's triangles and vertices (every tie-break of
  /// the stages is by index), and elements close on the surface are close in memory (a subdivided mesh lists its new
  /// vertices after the old ones; in that order the stages that walk the mesh run up to twice as slow). 0: every
  /// mesh (the default). Negative: never (the caller's order; the layout may then differ between orders by
  /// tie-breaks, docs/robustness.md, "Order independence").
  int reorderMinTriangles = 0;
  /// A mesh with fewer triangles than this is too coarse to carry the field and the fine grid (Blender's cube: 12
  /// triangles, every vertex a corner; no vertex is left free). runPipeline refines a copy by midpoint 1-to-4
  /// subdivision, which keeps the surface exactly, until it has at least this many triangles; the results then refer
  /// to the refined mesh (LayoutResult::refinement). So is a mesh whose every vertex lies on a sharp edge or the
  /// boundary (a CAD tessellation), until a vertex is free. 0: never refine.
  int minTriangles = 1000;
  /// A mesh of needles and caps (a CAD tessellation: long thin triangles fanned between feature curves) gives the
  /// field and the parametrization ill-conditioned systems and triangles with every corner on a feature curve.
  /// runPipeline then remeshes a copy isotropically (CGAL's isotropic_remeshing; the sharp edges, the boundary and the
  /// caller's feature edges stay on their curves, their corners stay put, every vertex lies on the input surface)
  /// into about max(#triangles, kRemeshMinTriangles) triangles; the results refer to the remeshed copy
  /// (LayoutResult::refinement, faceOrigin: the caller's triangle nearest each one). Auto remeshes when more than
  /// kSliverShare of the triangles have a smallest angle under kSliverAngleDegrees, and also, as a last resort, when
  /// the layout of the triangles as given ends without a fold-free parametrization or with holes in the fine quads
  /// (the layout on the remeshed copy is kept when it is better; docs/input.md).
  RemeshPolicy remesh = RemeshPolicy::Auto;
  /// Target edge length of a remeshed copy (in model units), or 0: the edge of the equilateral triangles that
  /// cover the mesh in max(#triangles, kRemeshMinTriangles, minTriangles) triangles. The loose parts of a mesh are
  /// remeshed at the whole mesh's length, so that a stray needle does not become thousands of triangles. Either way
  /// at least the length of the feature curves over that many triangles (a strip narrower than the edge stays bounded).
  double remeshEdgeLength = 0;
  static constexpr double kSliverAngleDegrees = 5.0;
  static constexpr double kSliverShare = 0.05;
  static constexpr int kRemeshMinTriangles = 20000;
};

/// The range of every numeric MeshOptions member.
inline constexpr OptionField<MeshOptions> kMeshOptionFields[] = {
    {"degenerateAreaTolerance", &MeshOptions::degenerateAreaTolerance, OptionRange::atLeast(0)},
    {"sharpAngleDegrees", &MeshOptions::sharpAngleDegrees, kSharpAngleRange},
    {"reorderMinTriangles", &MeshOptions::reorderMinTriangles, OptionRange::any()},
    {"minTriangles", &MeshOptions::minTriangles, OptionRange::closed(0, 10000000).withZero("never")},
    {"remeshEdgeLength", &MeshOptions::remeshEdgeLength, OptionRange::atLeast(0).withZero("automatic")},
};
/// Throws InvalidInput naming the first member outside its range (kMeshOptionFields) and its value.
void validate(const MeshOptions& options);

/// Numbers describing a valid mesh (after repair).
struct MeshStats {
  int vertices = 0;           ///< vertices after repair
  int triangles = 0;          ///< triangles after repair
  int edges = 0;              ///< undirected edges
  int boundaryEdges = 0;      ///< edges with one incident triangle
  int boundaryLoops = 0;      ///< closed boundary curves
  int components = 0;         ///< edge-connected components of triangles
  int eulerCharacteristic = 0; ///< V - E + F
  int genus = 0;              ///< (2 * components - chi - boundaryLoops) / 2
  int sharpEdges = 0;         ///< edges whose dihedral angle exceeds MeshOptions::sharpAngleDegrees
  double diagonal = 0;        ///< bounding-box diagonal
  double meanEdgeLength = 0;  ///< mean edge length
  double area = 0;            ///< total surface area
};

/// A validated triangle mesh with its half-edge structure.
struct Mesh {
  TriMesh om;                     ///< half-edge connectivity (OpenMesh), vertices and faces indexed as V and F
  RowMatrixXd V;                  ///< #V by 3 positions
  RowMatrixXi F;                  ///< #F by 3 counter-clockwise vertex indices
  std::vector<int> vertexOrigin;  ///< #V: index of each vertex in the caller's vertex array
  std::vector<int> faceOrigin;    ///< #F: index of each triangle in the caller's triangle array
  MeshStats stats;                ///< counts and measures of this mesh
  /// #V or empty: a fill-reducing elimination order of the vertices (METIS nested dissection of the edge graph),
  /// computed once by buildMesh for meshes without sharp edges whose per-vertex systems reach the supernodal solver's
  /// size (50k vertices and more). The curvature smoothing, the cross field and the parametrization order their
  /// systems by it (unknowns of a vertex and of its wedges one after the other) when they have no feature curves
  /// (those cut or merge the graph, and METIS's own order of the system is then much better); else each runs METIS.
  std::vector<int> eliminationOrder;
  /// #E or empty: edges the feature stage does not take as sharp, whatever their dihedral angle. On a remeshed copy,
  /// the pieces of the input's low-contrast creases (FeatureOptions::minSharpContrast, measured on the input): the
  /// remeshing keeps them in place, and its flat triangles beside them would raise their contrast.
  std::vector<char> lowContrastCreases;
  std::vector<std::string> warnings; ///< what repair changed (empty if nothing)

  int numVertices() const { return int(V.rows()); }
  int numFaces() const { return int(F.rows()); }
  int numEdges() const { return int(om.n_edges()); }
};

/// Validates a triangle soup and builds the half-edge mesh.
/// @param[in] V  #V by 3 vertex positions
/// @param[in] F  #F by 3 vertex indices (0-based), counter-clockwise
/// Throws InvalidInput, naming the problem and the first offending element, for: an empty mesh, indices out of
/// range, NaN/Inf coordinates, non-manifold edges, non-manifold (bowtie) vertices, inconsistent orientation, and
/// (with RepairPolicy::Reject) degenerate triangles, duplicate vertices/faces and unreferenced vertices.
Mesh buildMesh(const RowMatrixXd& V, const RowMatrixXi& F, const MeshOptions& options = {});

/// The half-edge mesh of arrays that are already a valid oriented 2-manifold (as buildMesh leaves them), without
/// repair or re-indexing: rows stay rows. `vertexOrigin` / `faceOrigin` are stored as given.
/// Throws AlgorithmFailure if the arrays are not manifold after all.
Mesh meshFromValidArrays(const RowMatrixXd& V, const RowMatrixXi& F, std::vector<int> vertexOrigin,
                         std::vector<int> faceOrigin, const MeshOptions& options = {});

/// METIS's nested-dissection order of the vertices of `mesh` on its edge graph (what buildMesh stores in
/// Mesh::eliminationOrder for large meshes): a permutation of 0..#V-1, the first vertex to eliminate first.
std::vector<int> vertexEliminationOrder(const Mesh& mesh);

/// Midpoint (1-to-4) subdivision: every edge split at its midpoint, every triangle into its three corner triangles and
/// the middle one (counter-clockwise as the original); the surface is unchanged. The old vertices keep their indices,
/// the midpoints follow them.
struct MidpointSubdivision {
  RowMatrixXd V;           ///< #V + #E by 3
  RowMatrixXi F;           ///< 4 #F by 3: rows 4 f .. 4 f + 3 lie in triangle f
  std::vector<int> parent; ///< #F': the triangle of the input each new triangle lies in
  /// The midpoint vertex of the input edge (a, b), or -1 if (a, b) is not an edge of the input.
  int midpoint(int a, int b) const;
  std::vector<std::array<int, 3>> edgeMidpoints; ///< (smaller end, larger end, midpoint), sorted
};
MidpointSubdivision subdivideMidpoint(const RowMatrixXd& V, const RowMatrixXi& F);

/// Reads OBJ / OFF / PLY / STL through OpenMesh's readers, keeping polygons as they are in the file.
/// @param[out] V  #V by 3 positions
/// @param[out] faces  polygon vertex lists (0-based)
/// Throws InvalidInput if the file is missing, malformed or truncated.
void readMeshFile(const std::string& path, RowMatrixXd& V, std::vector<std::vector<int>>& faces);

/// Converts polygon lists to triangles; throws InvalidInput naming the first face with other than 3 corners unless
/// `triangulate` is set, in which case polygons are fan-triangulated (convex polygons assumed).
RowMatrixXi trianglesFromPolygons(const std::vector<std::vector<int>>& faces, bool triangulate);

/// Length of the bounding-box diagonal of the rows of V (#V by 3); 0 if V has no rows.
double boundingDiagonal(const RowMatrixXd& V);

/// Dihedral angle (radians, 0 = flat) across an interior edge; 0 on boundary edges.
double dihedralAngle(const Mesh& mesh, int edge);

/// Corner index k in [0, 3) of vertex v in face f (throws if v is not a corner of f).
int cornerOf(const Mesh& mesh, int f, int v);

} // namespace tmesh
