// Diagnostics of a parametrization (public API of tmesh/parametrization.h): flipped triangles, fold vertices
// (parametric angle sums off by whole turns) and the seamlessness residual across interior edges.
#include "parametrization/common.h"

#include <algorithm>
#include <cmath>

namespace tmesh {

using param::Vec2;
using param::addCornerAngles;
using param::cornerIndex;
using param::isAngleDefect;
using param::rotateQuarterTurns;
using param::signedUvArea;

std::vector<int> flippedTriangles(const Mesh& mesh, const RowMatrixXd& uv) {
  TMESH_REQUIRE(uv.rows() == 3 * mesh.numFaces() && uv.cols() == 2,
                "uv must be #F*3 by 2 (" << 3 * mesh.numFaces() << " by 2), got " << uv.rows() << " by " << uv.cols());
  std::vector<int> out;
  for (int f = 0; f < mesh.numFaces(); ++f)
    if (!(signedUvArea(uv, f) > 0)) out.push_back(f);
  return out;
}

int countFlippedTriangles(const Mesh& mesh, const RowMatrixXd& uv) { return int(flippedTriangles(mesh, uv).size()); }

namespace {

/// The parametric angle sum of every vertex over its corners in uv, after checking the sizes of uv and quarterIndex.
std::vector<double> parametricAngleSums(const Mesh& mesh, const RowMatrixXd& uv, const Eigen::VectorXi& quarterIndex) {
  const int nv = mesh.numVertices(), nf = mesh.numFaces();
  TMESH_REQUIRE(uv.rows() == 3 * nf && uv.cols() == 2,
                "uv must be #F*3 by 2 (" << 3 * nf << " by 2), got " << uv.rows() << " by " << uv.cols());
  TMESH_REQUIRE(quarterIndex.size() == nv, "quarterIndex must have one entry per vertex (" << nv << "), got "
                                                                                           << quarterIndex.size());
  std::vector<double> sum(nv, 0.0);
  for (int f = 0; f < nf; ++f)
    addCornerAngles(mesh, f, {uv.row(3 * f).transpose(), uv.row(3 * f + 1).transpose(), uv.row(3 * f + 2).transpose()},
                    sum);
  return sum;
}

} // namespace

std::vector<int> angleDefectVertices(const Mesh& mesh, const RowMatrixXd& uv, const Eigen::VectorXi& quarterIndex) {
  const std::vector<double> sum = parametricAngleSums(mesh, uv, quarterIndex);
  std::vector<int> out;
  for (int v = 0; v < mesh.numVertices(); ++v)
    if (!mesh.om.is_boundary(mesh.om.vertex_handle(v)) && isAngleDefect(sum[v], quarterIndex[v])) out.push_back(v);
  return out;
}

std::vector<int> offGridBranchVertices(const Mesh& mesh, const RowMatrixXd& uv, const Eigen::VectorXi& quarterIndex) {
  const std::vector<double> sum = parametricAngleSums(mesh, uv, quarterIndex);
  std::vector<char> offGrid(mesh.numVertices(), 0);
  const auto offInteger = [](double s) { return std::abs(s - std::round(s)) > 1e-6; };
  for (int c = 0; c < 3 * mesh.numFaces(); ++c)
    if (offInteger(uv(c, 0)) || offInteger(uv(c, 1))) offGrid[mesh.F(c / 3, c % 3)] = 1;
  // A cone (non-zero quarter index) is an integer variable; a boundary vertex of 360 degrees is a whole turn, less
  // half a quarter of rounding noise.
  std::vector<int> out;
  for (int v = 0; v < mesh.numVertices(); ++v) {
    if (!offGrid[v]) continue;
    const bool boundary = mesh.om.is_boundary(mesh.om.vertex_handle(v));
    if (boundary ? sum[v] > 4 * param::kHalfPi - 0.5 * param::kHalfPi
                 : quarterIndex[v] == 0 && isAngleDefect(sum[v], 0))
      out.push_back(v);
  }
  return out;
}

double seamResidual(const Mesh& mesh, const Parametrization& param) {
  const auto& om = mesh.om;
  const auto& uv = param.uv;
  TMESH_REQUIRE(uv.rows() == 3 * mesh.numFaces() && uv.cols() == 2, "uv must be #F*3 by 2");
  TMESH_REQUIRE(int(param.edgeRotation.size()) == mesh.numEdges() && param.edgeTranslation.rows() == mesh.numEdges(),
                "edgeRotation / edgeTranslation must have one entry per edge");
  if (uv.rows() == 0) return 0;
  double extent = (uv.colwise().maxCoeff() - uv.colwise().minCoeff()).maxCoeff();
  double worst = 0;
  for (int e = 0; e < mesh.numEdges(); ++e) {
    auto eh = om.edge_handle(e);
    if (om.is_boundary(eh)) continue;
    auto h0 = om.halfedge_handle(eh, 0);
    int A = om.face_handle(h0).idx(), B = om.face_handle(om.halfedge_handle(eh, 1)).idx();
    Vec2 t = param.edgeTranslation.row(e).transpose();
    for (int p : {om.from_vertex_handle(h0).idx(), om.to_vertex_handle(h0).idx()}) {
      Vec2 a = uv.row(3 * A + cornerIndex(mesh, A, p)).transpose();
      Vec2 b = uv.row(3 * B + cornerIndex(mesh, B, p)).transpose();
      worst = std::max(worst, (b - rotateQuarterTurns(a, param.edgeRotation[e]) - t).norm());
    }
  }
  return worst / std::max(extent, 1e-300);
}
} // namespace tmesh
