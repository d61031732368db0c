#include "tmesh/limits.h"

#include "tmesh/errors.h"

#include <cmath>
#include <iomanip>
#include <sstream>

namespace tmesh {

double estimateFineQuads(const Mesh& mesh, const ParametrizationOptions& options) {
  validate(options); // unitInEdgeLengths > 0
  const double unit = options.unitInEdgeLengths;
  const double edge = mesh.stats.meanEdgeLength;
  TMESH_REQUIRE(std::isfinite(edge) && edge > 0, "mean edge length must be positive, got " << edge);
  // area / (unit * edge)^2, computed as (sqrt(area) / (unit * edge))^2 so that a huge ratio becomes +inf instead
  // of overflowing in an intermediate; area and edge are both within the coordinate range buildMesh accepts.
  const double side = std::sqrt(std::max(mesh.stats.area, 0.0)) / edge / unit;
  return side * side;
}

void checkResolution(const Mesh& mesh, const ParametrizationOptions& options, double maxFineQuads) {
  TMESH_REQUIRE(std::isfinite(maxFineQuads) && maxFineQuads > 0,
                "the fine quad limit must be a positive number, got " << maxFineQuads);
  const double estimate = estimateFineQuads(mesh, options);
  if (!(estimate > maxFineQuads)) return;
  // The unit that gives exactly the limit (quads scale as 1 / unit^2), finite even when the estimate is +inf.
  const double minUnit =
      std::sqrt(std::max(mesh.stats.area, 0.0)) / mesh.stats.meanEdgeLength / std::sqrt(maxFineQuads);
  std::ostringstream os;
  os << std::setprecision(3) << "the resolution is too fine: a unit of " << options.unitInEdgeLengths
     << " mean edge lengths gives about ";
  if (std::isfinite(estimate))
    os << estimate << " fine quads (limit " << maxFineQuads << ", about " << estimate * kBytesPerFineQuad / 1e9
       << " GB of memory)";
  else
    os << "more than 1e308 fine quads (limit " << maxFineQuads << ")";
  // 4 significant digits and 0.1% margin: the printed value itself passes the check.
  os << "; use a unit of at least " << std::setprecision(4) << minUnit * 1.001
     << " (--unit, options.param.unit_in_edge_lengths)";
  throw InvalidInput(os.str());
}

} // namespace tmesh
