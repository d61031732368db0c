#pragma once
/// Field-aligned T-meshes on the fine quad mesh and their initial construction.
/// Paper: Myles, Pietroni, Kovacs, Zorin 2010, "Feature-aligned T-meshes", Section 5.1 (T-meshes, attached sets,
/// field-aligned edge moves) and Section 5.2 (singularity cell expansion, hole closing, splitting into quads,
/// T-joints, regularization).
///
/// Representation. Everything is combinatorial on the fine quads of a QuadMesh: a layout is one face label per fine
/// quad (PatchLayout::label). T-mesh edges are the fine sides whose two quads carry different labels (plus boundary
/// and feature sides); parametric lengths are counts of fine quad sides; moving an edge by one step moves each of its
/// fine sides to the parallel grid line across the quad in front. Walking always goes through adjacentQuad /
/// adjacentSide (never through (i, j) arithmetic), so neighbouring quads may live in different (rotated) charts.
///
/// Frames. A walking frame (quad q, side e) says: "+x" leaves q through side e, "+y" through side (e + 1) % 4, "-x"
/// through (e + 2) % 4 and "-y" through (e + 3) % 4. In that frame the quad's local corners are (0,0) = corner
/// (e + 3) % 4, (1,0) = corner e, (1,1) = corner (e + 1) % 4, (0,1) = corner (e + 2) % 4.
///
/// Patch-local coordinates. Fine quad q of patch P occupies the unit cell [s, s+1] x [t, t+1] of [0, L] x [0, W];
/// its `rotation` r is the quad corner placed at (s, t): quad corner c sits at (s, t) + P[(c - r) mod 4] with
/// P = {(0,0), (1,0), (1,1), (0,1)} (counter-clockwise, like the quad's own corners).

#include "tmesh/errors.h"
#include "tmesh/options.h"
#include "tmesh/quad_mesh.h"

#include <nlohmann/json.hpp>

#include <array>
#include <string>
#include <vector>

namespace tmesh {

/// An oriented fine side: side `side` of quad `quad`. The quad is "behind" the side, the quad across it is "in front";
/// moving the side forward by one step moves it to the opposite side of the quad in front.
struct FineEdge {
  int quad = -1;
  int side = -1;
  bool operator==(const FineEdge& o) const { return quad == o.quad && side == o.side; }
};

/// A set of fine sides on one parametric line, ordered along the line, all with the same front side: the union of
/// the T-edges of an attached set A^c(e) or a regularly attached set RA^c(e).
struct EdgeSet {
  std::vector<FineEdge> edges; ///< in order along the line
  bool closed = false;         ///< the line closes on itself (e.g. a loop around a torus)
};

/// Kind of a face of a PatchLayout.
enum class FaceKind {
  Cell, ///< k-gonal singularity cell (Section 5.2): k rectangular sectors around a seed vertex
  Rect  ///< parametric rectangle (a patch)
};

/// A face of a PatchLayout. Cells keep their seed; rectangles keep the frame found by the last validation.
struct LayoutFace {
  FaceKind kind = FaceKind::Rect;
  bool alive = true;
  int size = 0;                ///< number of fine quads carrying this label
  int anyQuad = -1;            ///< some fine quad of the face (kept up to date by the moves)
  int seedVertex = -1;         ///< Cell: the singular (or concave boundary) vertex at its centre
  bool seedOnBoundary = false; ///< Cell: the seed is a boundary vertex (sectors 0 and k-1 end on the boundary)
  std::vector<std::array<int, 2>> sectorFrames; ///< Cell: per sector j, frame (quad at the seed, +x side) with +x
                                                ///<   along separatrix j and +y along separatrix j + 1
  std::vector<int> extent;             ///< Cell: a_j, distance of edge j (perpendicular to separatrix j) from the seed;
                                       ///<   sector j is the rectangle [0, a_j) x [0, a_{j+1})
  std::array<int, 2> origin{{-1, -1}}; ///< Rect: frame of the quad at local (0, 0)
  int length = 0;                      ///< Rect: L, quads along +x
  int width = 0;                       ///< Rect: W, quads along +y
};

/// A layout of the fine quads into labelled faces, with the edge operations of Section 5.1.
/// Validity of a face: a Cell is exactly the union of its sectors, a Rect exactly an L x W grid; in both, interior
/// fine vertices are regular (valence 4, not on the boundary), interior fine sides are not features (for a Cell,
/// sides on its separatrices may be features), and the face touches itself only along its grid adjacencies.
class PatchLayout {
public:
  explicit PatchLayout(const QuadMesh& quads);

  const QuadMesh& quads() const { return *quads_; }
  const std::vector<int>& label() const { return label_; } ///< #Q: face id, -1 = hole (not covered)
  const std::vector<LayoutFace>& faces() const { return faces_; }
  int numQuads() const { return int(label_.size()); }
  bool vertexOnBoundary(int v) const { return onBoundary_[v] != 0; }
  bool vertexRegular(int v) const;                                             ///< interior valence 4
  const std::vector<int>& vertexQuads(int v) const { return vertexQuads_[v]; } ///< (4 q + corner) incident at v

  /// Adds a face and gives it the listed (hole) quads; returns its id.
  int addFace(const LayoutFace& face, const std::vector<int>& quads);
  /// Gives quad q the label `face` (-1 = hole), keeping sizes and the undo log up to date.
  void setLabel(int q, int face);
  /// Removes a face whose quads have all been relabelled.
  void killFace(int face);
  /// Makes quad q (which must carry the label) the face's anchor, the quad its validation starts from.
  void setAnchor(int face, int q);
  /// Records the rectangle of a Rect face without walking it: for a face known to be valid, such as a
  /// sub-rectangle of a valid rectangle (validateFace computes the same fields by walking).
  void setRect(int face, const std::array<int, 2>& origin, int length, int width);
  /// Drops the faces appended after the first `count` (each must have no quads left, e.g. after a rollback).
  void truncateFaces(int count);

  /// Steps a frame in direction dir (0 +x, 1 +y, 2 -x, 3 -y); false at the boundary.
  bool step(std::array<int, 2>& frame, int dir) const;
  /// True if the fine side is a T-mesh edge: boundary, feature, or different labels on its two quads.
  bool isTBoundary(int q, int side) const;
  /// Quad in front of a fine edge (-1 on the boundary) and its side index there.
  FineEdge across(const FineEdge& e) const;

  /// Checks the shape of one face (see the class comment); updates the Rect frame / Cell extents.
  bool validateFace(int face);
  /// validateFace for a Cell face that has just grown by the quads `added` (labelled with it since its last
  /// validation, nothing else changed) across the end of separatrix j: if its recorded extents are current but for
  /// those quads and the grown cell has the same extents but extent j + 1, only the new strip and its contact with
  /// the cell are checked (O(perimeter), the same answer as the full check); otherwise the full check.
  bool validateGrownCell(int face, int j, const std::vector<int>& added);
  /// Corner of a frame's quad between the sides leaving it in grid directions a and b (perpendicular).
  int frameCorner(const std::array<int, 2>& frame, int a, int b) const;
  /// Whether the four corner vertices of the rectangle F (origin, length, width recorded) are four different fine
  /// vertices (a rectangle that closes on itself around a thin tube has two equal ones).
  bool rectCornersDistinct(const LayoutFace& F) const;
  /// Checks every live face and that every quad is covered; returns false with a reason.
  bool validateAll(std::string* why = nullptr);

  /// The union of the attached set A^c(e) (regular = false) or the regularly attached set RA^c(e) (regular = true)
  /// of the T-edges through the fine edge e: the fine T-edges along e's parametric line reached by continuing
  /// through regular fine vertices that are straight points or T-joints (A^c) or also crosses (RA^c). This is the
  /// transitive closure of "shares a fine edge" (plus "collinear through a regular endpoint") computed by walking
  /// the line, so it is linear in the result. Empty if e is not a T-mesh edge.
  EdgeSet attachedSet(const FineEdge& e, bool regular) const;
  /// Largest number of steps (<= cap) by which the whole set can be moved forward with every face staying valid
  /// (no singularity swept, no feature/boundary crossed, no face collapsing). Leaves the layout unchanged.
  int maxMoveDistance(const EdgeSet& set, int cap);
  /// Moves the set forward by d steps (faces behind grow, faces or holes in front shrink). All or nothing:
  /// returns false and restores the layout if a step is invalid. On success `set` is updated to the new position.
  bool moveEdgeSet(EdgeSet& set, int d);

  /// Undo log: mark() returns a position, rollback(pos) restores every label set since then.
  size_t mark() const { return undo_.size(); }
  void rollback(size_t pos);

  /// Fine vertex classification from the labels: number of incident T-mesh fine edges, and whether the vertex is a
  /// T-mesh vertex (singular, corner of some face, T-joint, cross, or boundary corner).
  int tDegree(int v) const;
  bool isTVertex(int v) const;
  /// Interior regular vertex with exactly three incident T-mesh fine edges.
  bool isTJoint(int v) const;
  int countTJoints() const;
  /// countTJoints() now minus countTJoints() at mark pos, counted on the vertices of the quads relabelled since then
  /// (a vertex's status depends only on the labels of its quads). Leaves the layout unchanged.
  int tJointChangeSince(size_t pos);

private:
  bool validateRect(int face);
  bool validateCell(int face);
  bool cellExtents(int face, std::vector<int>& ext);
  bool shapeCurrent(int face) const;
  bool stepSet(EdgeSet& set);
  bool stepRect(int face, const std::vector<FineEdge>& crossed, bool grows);
  bool rectCurrent(int face) const;
  void recordRect(int face, const std::array<int, 2>& origin, int length, int width);
  void recordCell(int face, const std::vector<int>& extent);

  const QuadMesh* quads_;
  std::vector<int> label_;
  std::vector<LayoutFace> faces_;
  std::vector<char> onBoundary_;
  std::vector<std::vector<int>> vertexQuads_;
  std::vector<std::pair<int, int>> undo_;       // (quad, previous label)
  std::vector<std::array<int, 3>> undoAnchors_; // anyQuad of the previous and the new face before the change
  std::vector<int> stamp_;                      // scratch for validation
  int stampValue_ = 0;
  // Per face: label changes to or from it (setLabel, rollback), and their count when its shape (a Rect's origin,
  // length and width; a Cell's extents) was last recorded by a validation or setRect; equal = the recorded shape is
  // the face's current one.
  std::vector<uint64_t> labelChanges_, shapeRecordedAt_;
};

/// Defaults: the initialisers; ranges: kTMeshOptionFields below.
struct TMeshOptions {
  /// Close holes by moving attached sets (Section 5.2); false: every hole becomes an additional cell.
  bool closeHoles = true;
  /// Remove T-joints by moving regularly attached sets (Section 5.2, "T-mesh regularization").
  bool regularize = true;
  /// Passes over the regularization candidates; each pass re-collects the candidates.
  int regularizationPasses = 3;
  /// Seed concave boundary corners (boundary vertices with 3 or more quads) like singularities.
  bool seedBoundaryCorners = true;
  /// Run the full validation at the end and throw AlgorithmFailure if it fails.
  bool validate = true;
};

/// The range of every numeric TMeshOptions member.
inline constexpr OptionField<TMeshOptions> kTMeshOptionFields[] = {
    {"regularizationPasses", &TMeshOptions::regularizationPasses, OptionRange::atLeast(0)},
};
/// Throws InvalidInput naming the first member outside its range (kTMeshOptionFields) and its value.
void validate(const TMeshOptions& options);

/// Type of a T-mesh vertex (Section 5.1).
enum class TVertexType {
  Regular,      ///< valence 4 in the interior, 3 on the boundary, and boundary corners
  TJoint,       ///< interior, valence 3, one stem edge
  Extraordinary ///< interior fine vertex of valence other than 4 (a singularity)
};

struct TMeshVertex {
  int quadVertex = -1;      ///< index into QuadMesh::V
  Eigen::Vector3d position; ///< 3D position (QuadMesh::V row)
  TVertexType type = TVertexType::Regular;
  bool onBoundary = false; ///< on the mesh boundary
  int valence = 0;         ///< number of incident T-mesh edges
};

/// A T-mesh edge: a chain of fine sides along one parametric line between two consecutive T-mesh vertices.
struct TMeshEdge {
  int v0 = -1, v1 = -1;                 ///< T-mesh vertex ids
  int length = 0;                       ///< parametric length (fine sides)
  std::array<int, 2> patches{{-1, -1}}; ///< patch on each side (-1 on the boundary)
  std::vector<FineEdge> fineEdges;      ///< in order from v0 to v1, as sides of the quads of patches[0]
};

/// Patch (face of the T-mesh): a parametric rectangle of fine quads.
struct TMeshPatch {
  std::array<int, 4> corners{{-1, -1, -1, -1}}; ///< T-mesh vertex ids at local (0,0), (L,0), (L,W), (0,W)
  std::vector<int> boundaryLoop; ///< T-mesh vertex ids counter-clockwise from corners[0], T-joints included
  std::array<int, 4> cornerInLoop{{0, 0, 0, 0}}; ///< position of each corner in boundaryLoop
  std::array<std::vector<int>, 4> sides; ///< T-edges: T-mesh edge ids along sides 0 (t = 0), 1 (s = L), 2 (t = W),
                                         ///<   3 (s = 0), counter-clockwise
  int length = 0;                        ///< L: parametric size along s
  int width = 0;                         ///< W: parametric size along t
  double aspect = 1;                     ///< max(L, W) / min(L, W)
  std::vector<int> quads;                ///< fine quads, row by row (t major, s minor)
};

/// Where a fine quad sits in its patch.
struct QuadInPatch {
  int patch = -1;
  int s = 0, t = 0; ///< lower-left corner of its unit cell in patch-local coordinates
  int rotation = 0; ///< quad corner placed at (s, t) (see the header comment)
};

struct TMeshStats {
  int seeds = 0;               ///< singularities (and concave boundary corners) that started a cell
  int seedsSkipped = 0;        ///< seeds whose one-ring overlapped an earlier cell (left to the hole filling)
  int expectedSplitCells = 0;  ///< sum over seeds of their sector count k (= 4 - quarter index in the interior)
  int initialCells = 0;        ///< k-gonal cells after expansion and hole closing (seed cells + additional cells)
  int holes = 0;               ///< hole regions after the expansion
  int holesClosed = 0;         ///< closed by moving two attached sets
  int additionalCells = 0;     ///< cells created to fill holes that could not be closed (incl. the fallback filling)
  int nonRectangularHoles = 0; ///< holes that were not a single rectangle (filled by greedy rectangles)
  int splitCells = 0;          ///< faces after splitting the cells into quads (before regularization)
  int tJointsBeforeRegularization = 0;
  int regularizationMoves = 0;
  int patches = 0;
  int vertices = 0; ///< T-mesh vertices
  int tJoints = 0;
  int extraordinary = 0;
  int edges = 0; ///< T-mesh edges
  double seconds = 0;
};

/// The T-mesh: patches, vertices and edges, with the fine-quad layout it was read from.
struct TMesh {
  std::vector<TMeshVertex> vertices;
  std::vector<TMeshEdge> edges;
  std::vector<TMeshPatch> patches;
  std::vector<QuadInPatch> quadPatch;   ///< #Q: patch and patch-local cell of every fine quad
  std::vector<int> quadVertexToTVertex; ///< #QV: T-mesh vertex id or -1
  TMeshStats stats;
  std::vector<std::string> warnings;
};

/// Builds the initial T-mesh of Section 5.2 on the fine quad mesh (QuadMesh adjacency must be filled).
/// Throws InvalidInput for a quad mesh without adjacency, AlgorithmFailure if the result is not valid.
TMesh buildInitialTMesh(const QuadMesh& quads, const TMeshOptions& options = {}, const ProgressCallback& progress = {});

/// Singularity adjacency (Section 6): the cell of seed vertex v grown alone on `layout` (whose quads must all be holes
/// where it grows), each edge until its next strip would leave the mesh, meet the cell itself, or make the cell
/// invalid (a singularity or a feature inside). Returns the cell (sectorFrames, extent, seedOnBoundary; sector j is
/// [0, extent[j]) x [0, extent[j + 1]) in frame sectorFrames[j]), or a face without sectors if v cannot seed a cell.
/// The layout is left as it was.
LayoutFace expandSingleCell(PatchLayout& layout, int v);

/// T-mesh regularization (Section 5.2, Figure 8b) on a layout of valid rectangles: edges between two T-joints whose
/// stems are on opposite sides are collapsed, shortest first, by moving the regularly attached sets RA^c of the two
/// stems towards each other (a move is kept only if valid and if it lowers the T-joint count). Returns the number of
/// collapses; `passes` re-collects the candidates that many times at most.
int regularizeLayout(PatchLayout& layout, int passes = 3, const ProgressCallback& progress = {});

/// Reads the T-mesh off a layout whose faces are all valid rectangles covering every quad.
TMesh tmeshFromLayout(PatchLayout& layout);

/// Full validation: every patch has four distinct corners, T-joints have valence 3 and one stem, every quad is in
/// exactly one patch, patches are edge-connected per mesh component, patch-local cells tile [0,L] x [0,W] exactly
/// (no overlap, area sum L W), opposite sides have equal parametric length, no singularity inside a patch or on a
/// side except at corners, no feature side inside a patch. Returns an empty string if valid, else the first problem.
std::string validateTMesh(const QuadMesh& quads, const TMesh& tmesh);

/// Maps patch-local coordinates: quad-local (a, b) of quad q (corner 0 at (0,0), 1 at (1,0), 3 at (0,1)) to the
/// (s, t) of its patch.
Eigen::Vector2d quadToPatch(const TMesh& tmesh, int q, double a, double b);

/// Per input triangle: patch holding its centroid (through QuadMesh::triangleQuad) and its corners' patch-local
/// (s, t) (through QuadMesh::triangleCornerInQuad).
struct TrianglePatchMap {
  Eigen::VectorXi patch; ///< #F: patch id (-1 if the triangle has no quad)
  RowMatrixXd st;        ///< #F*3 by 2: corner k of triangle f at row 3 f + k
};
TrianglePatchMap mapTrianglesToPatches(const QuadMesh& quads, const TMesh& tmesh);

/// Attached sets on the T-mesh itself (union-find over T-edges = patch sides): the T-edges (patch, side) attached
/// to (patch, side) transitively through shared T-mesh edges (and, if regular, through collinear edges meeting at a
/// regular vertex).
std::vector<std::array<int, 2>> attachedTEdges(const QuadMesh& quads, const TMesh& tmesh, int patch, int side,
                                               bool regular);

/// patches.obj: fine quads grouped `g patch_N`, per-corner patch-local UV (s, t).
void writePatchesObj(const QuadMesh& quads, const TMesh& tmesh, const std::string& path);
/// tmesh.obj: T-mesh vertices and one polygon per patch through its boundary loop (T-joints included).
void writeTMeshObj(const TMesh& tmesh, const std::string& path);
/// The T-mesh part of layout.json: vertices (position, type), patches (corners, boundary loop, L, W, aspect, quads)
/// and the stats.
nlohmann::ordered_json tmeshJson(const TMesh& tmesh);

/// Name of a vertex type ("regular", "tjoint", "extraordinary").
const char* tVertexTypeName(TVertexType type);

} // namespace tmesh
