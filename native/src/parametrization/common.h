#pragma once
// Shared vocabulary of the parametrization stage (Myles et al. 2010, Section 4): type aliases, constants and the
// small geometry helpers every step uses (corner indices, corner angles, the fold test of angleDefectVertices).
#include "tmesh/parametrization.h"

#include "detail/quarter_turns.h"

#include <Eigen/SparseCore>

#include <array>
#include <chrono>
#include <utility>
#include <vector>

namespace tmesh::param {

using Vec3 = Eigen::Vector3d;
using Vec2 = Eigen::Vector2d;
using SpMat = Eigen::SparseMatrix<double>;
using RowSpMat = Eigen::SparseMatrix<double, Eigen::RowMajor>;
using SparseVec = std::vector<std::pair<int, double>>;
using Clock = std::chrono::steady_clock;
using HalfedgeHandle = TriMesh::HalfedgeHandle;

constexpr double kHalfPi = 0.5 * M_PI;
constexpr const char* kStage = "parametrization";

inline double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
using detail::mod4;
using detail::rotateQuarterTurns;
inline Vec3 pos(const Mesh& mesh, int v) { return mesh.V.row(v).transpose(); }

/// x rotated by k quarter turns counter-clockwise around the unit normal n (x in the plane of n).
Vec3 rotateQuarter(Vec3 x, const Vec3& n, int k);

/// Angle from d to x, counter-clockwise around n.
double angleAround(const Vec3& x, const Vec3& d, const Vec3& n);

int cornerIndex(const Mesh& mesh, int f, int v);

double signedUvArea(const RowMatrixXd& uv, int f);

/// The parametric corner angles of a triangle with corners p[0..2] in (u, v).
std::array<double, 3> cornerAngles(const std::array<Vec2, 3>& p);

/// Adds the parametric corner angles of triangle f, corners p[0..2] in (u, v), to the angle sums of its vertices.
void addCornerAngles(const Mesh& mesh, int f, const std::array<Vec2, 3>& p, std::vector<double>& sum);

/// Whether an interior vertex with parametric angle sum `sum` is a fold for its quarter index: winding errors are
/// whole turns, so half a quarter separates them from rounding noise.
inline bool isAngleDefect(double sum, int quarterIndex) {
  return std::abs(sum - (4 - quarterIndex) * kHalfPi) > 0.5 * kHalfPi;
}

/// What in a map leaves grid cells of the fine quads as holes: branch vertices off the grid and boundary edges released
/// from their iso-lines (compared after flips and folds by the release passes and the attempt chain).
inline int holeCauses(const Parametrization& p) { return p.offGridBranchVertices + p.releasedBoundaryEdges; }

/// Marks the vertices within `rings` rings of the marked set; `front` lists the marked vertices to grow from.
void growVertexRings(const Mesh& mesh, std::vector<char>& marked, std::vector<int> front, int rings);

} // namespace tmesh::param
