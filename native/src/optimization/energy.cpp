// T-mesh optimization (Myles et al. 2010, Section 5.3): the energy of a patch, (1/L + 1/W) times the aspect and
// geometric-error penalties. The error fits cubic Bezier curves to 8 x 8 samples of the patch's surface; it serves
// the optimizer's faces (walked on the layout) and the public patchGeometricError (on a finished T-mesh).
#include "optimization/optimizer.h"

namespace tmesh {
namespace opt {
namespace {

/// 1 + w(ratio - 1) with w(t) = k t^3 for t > 0 (the multiplicative penalty of Section 5.3).
double penalty(double ratio, double k) {
  const double t = ratio - 1.0;
  return t > 0 ? 1.0 + k * t * t * t : 1.0;
}

/// Point at quad-local (a, b) of quad q whose corner c00 sits at local (0, 0) (corners counter-clockwise).
Eigen::Vector3d quadPoint(const QuadMesh& qm, int q, int c00, double a, double b) {
  const Eigen::Vector3d p00 = qm.V.row(qm.Q(q, c00)).transpose();
  const Eigen::Vector3d p10 = qm.V.row(qm.Q(q, (c00 + 1) % 4)).transpose();
  const Eigen::Vector3d p11 = qm.V.row(qm.Q(q, (c00 + 2) % 4)).transpose();
  const Eigen::Vector3d p01 = qm.V.row(qm.Q(q, (c00 + 3) % 4)).transpose();
  return (1 - a) * (1 - b) * p00 + a * (1 - b) * p10 + a * b * p11 + (1 - a) * b * p01;
}

/// Root mean square residual of cubic Bezier curves (end points interpolated, inner control points by least
/// squares) through the rows and columns of an 8 x 8 sample grid (row-major, s minor).
double bezierNetworkRms(const std::array<Eigen::Vector3d, 64>& P) {
  static const auto basis = [] {
    std::array<std::array<double, 4>, 8> B{};
    for (int k = 0; k < 8; ++k) {
      const double t = k / 7.0, u = 1 - t;
      B[k] = {u * u * u, 3 * u * u * t, 3 * u * t * t, t * t * t};
    }
    return B;
  }();
  static const Eigen::Matrix2d inverse = [] {
    Eigen::Matrix2d M = Eigen::Matrix2d::Zero();
    for (int k = 0; k < 8; ++k) {
      M(0, 0) += basis[k][1] * basis[k][1];
      M(0, 1) += basis[k][1] * basis[k][2];
      M(1, 1) += basis[k][2] * basis[k][2];
    }
    M(1, 0) = M(0, 1);
    return Eigen::Matrix2d(M.inverse());
  }();
  double sum = 0;
  std::array<Eigen::Vector3d, 8> d;
  for (int curve = 0; curve < 16; ++curve) {
    auto sample = [&](int k) -> const Eigen::Vector3d& {
      return curve < 8 ? P[size_t(curve) * 8 + k] : P[size_t(k) * 8 + (curve - 8)];
    };
    const Eigen::Vector3d p0 = sample(0), p3 = sample(7);
    Eigen::Vector3d r1 = Eigen::Vector3d::Zero(), r2 = Eigen::Vector3d::Zero();
    for (int k = 0; k < 8; ++k) {
      d[k] = sample(k) - basis[k][0] * p0 - basis[k][3] * p3;
      r1 += basis[k][1] * d[k];
      r2 += basis[k][2] * d[k];
    }
    const Eigen::Vector3d c1 = inverse(0, 0) * r1 + inverse(0, 1) * r2;
    const Eigen::Vector3d c2 = inverse(1, 0) * r1 + inverse(1, 1) * r2;
    for (int k = 0; k < 8; ++k) sum += (d[k] - basis[k][1] * c1 - basis[k][2] * c2).squaredNorm();
  }
  return std::sqrt(sum / (16.0 * 8.0));
}

/// Geometric error of an L x W patch: cell(i, j, x, y) gives the quad and its (0, 0) corner of the cell (x, y)
/// holding sample (i, j) (row-major samples, i along the length).
template <class CellQuad>
double sampledError(const QuadMesh& qm, int L, int W, const CellQuad& cell, double diagonal) {
  std::array<Eigen::Vector3d, 64> P;
  for (int j = 0; j < 8; ++j) {
    const double t = W * (j / 7.0);
    const int y = std::min(int(std::floor(t)), W - 1);
    for (int i = 0; i < 8; ++i) {
      const double s = L * (i / 7.0);
      const int x = std::min(int(std::floor(s)), L - 1);
      const auto [q, c00] = cell(i, j, x, y);
      P[size_t(j) * 8 + i] = quadPoint(qm, q, c00, s - x, t - y);
    }
  }
  return bezierNetworkRms(P) / diagonal;
}

} // namespace

double errorUnit(const QuadMesh& qm) {
  const double d = boundingDiagonal(qm.V);
  return d > 0 ? d : 1.0;
}

double meanQuadEdge(const QuadMesh& qm) {
  double sum = 0;
  for (Eigen::Index q = 0; q < qm.Q.rows(); ++q)
    for (int k = 0; k < 4; ++k) sum += (qm.V.row(qm.Q(q, (k + 1) % 4)) - qm.V.row(qm.Q(q, k))).norm();
  return qm.Q.rows() > 0 ? sum / (4.0 * double(qm.Q.rows())) : 0.0;
}

double quadArea(const QuadMesh& qm) {
  double area = 0;
  for (Eigen::Index q = 0; q < qm.Q.rows(); ++q) {
    const Eigen::Vector3d a = qm.V.row(qm.Q(q, 0)), b = qm.V.row(qm.Q(q, 1)), c = qm.V.row(qm.Q(q, 2)),
                          d = qm.V.row(qm.Q(q, 3));
    area += 0.5 * ((b - a).cross(c - a).norm() + (c - a).cross(d - a).norm());
  }
  return area;
}

double Optimizer::sizeEnergy(int Lx, int Wy) const {
  double e = 1.0 / Lx + 1.0 / Wy;
  if (opt_.maxAspect > 0)
    e *= penalty(double(std::max(Lx, Wy)) / std::min(Lx, Wy) / opt_.maxAspect, opt_.penaltyWeight);
  if (maxQuads_ > 0) e *= penalty(double(Lx) * Wy / maxQuads_, opt_.penaltyWeight);
  return e;
}

double Optimizer::faceEnergy(int f, bool validate, double* error) {
  ++stats.evaluated;
  if (L_.faces()[f].size == 0) return 0.0;
  if (validate && (L_.faces()[f].kind != FaceKind::Rect || !L_.validateFace(f) || !L_.rectCornersDistinct(L_.faces()[f])))
    return kInf;
  const LayoutFace& F = L_.faces()[f];
  const int Lx = F.length, Wy = F.width;
  double e = sizeEnergy(Lx, Wy);
  double err = 0;
  if (opt_.maxError > 0) {
    std::array<std::array<int, 2>, 64> cells;
    sampleCells(F, cells);
    err = sampledError(
        qm_, Lx, Wy,
        [&](int i, int j, int, int) {
          const auto& g = cells[size_t(j) * 8 + i];
          return std::pair<int, int>{g[0], mod4(g[1] + 3)};
        },
        diagonal_);
    e *= penalty(err / opt_.maxError, opt_.penaltyWeight);
  }
  if (error) *error = err;
  return e;
}

} // namespace opt

OptimizationOptions withTargetArea(const OptimizationOptions& options, double surfaceArea) {
  if (options.targetPatches <= 0 || !(surfaceArea > 0)) return options;
  OptimizationOptions out = options;
  out.maxPatchArea = surfaceArea / options.targetPatches;
  out.areaIsTarget = true;
  out.targetPatches = 0;
  return out;
}

double patchGeometricError(const QuadMesh& quads, const TMesh& tmesh, int patch, double diagonal) {
  TMESH_REQUIRE(patch >= 0 && patch < int(tmesh.patches.size()), "patch " << patch << " out of range");
  TMESH_REQUIRE(diagonal > 0, "diagonal must be > 0");
  const TMeshPatch& P = tmesh.patches[patch];
  TMESH_REQUIRE(int(P.quads.size()) == P.length * P.width, "patch " << patch << " has no quad grid");
  return opt::sampledError(
      quads, P.length, P.width,
      [&](int, int, int x, int y) {
        const int q = P.quads[size_t(y) * P.length + x];
        return std::pair<int, int>{q, tmesh.quadPatch[q].rotation};
      },
      diagonal);
}

} // namespace tmesh
