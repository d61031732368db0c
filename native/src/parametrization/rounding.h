#pragma once
// Rounding of the parametrization (Myles et al. 2010, Section 4: "modest rounding" of every integer variable at once)
// and the release of feature iso-lines whose curve folds onto itself in the unrounded solution.
#include "parametrization/seamless_system.h"

#include <functional>

namespace tmesh::param {

/// A feature or boundary edge (p, q) of triangle `face` on an iso-line of component `comp`, with its deviation from
/// the field axis it follows (radians).
struct IsoConstraint {
  int face, p, q, comp, edge;
  double deviation;
};

/// Finds sectors around vertices, bounded by two iso-constrained feature edges, whose parametric angle closes to 0
/// in the solution `wedgeUv`, and marks one bounding edge of each (the one deviating more from the field) in
/// `dropIso`. Returns the number of edges marked.
int releaseFoldedFeatureEdges(const Mesh& mesh, const std::vector<IsoConstraint>& iso, std::vector<char>& dropIso,
                              const std::function<Vec2(int)>& wedgeUv, const std::vector<int>& cornerWedge);

/// Rounds every roundable free variable to an integer, all at once but in order of confidence (closest to an
/// integer first): the nearest integer unless that makes a triangle whose corners are then fully determined collapse
/// to a line or flip, in which case the other neighbouring integer is tried. Returns the number of variables whose
/// nearest integer was rejected. `preferred` (empty, or one entry per free variable) gives, where it is not NaN, the
/// integer to try first instead of the nearest one.
int roundWithoutCollapse(const Problem& P, const std::vector<char>& roundable, Eigen::VectorXd& value,
                         std::vector<char>& fixed, const std::vector<double>& preferred = {});

} // namespace tmesh::param
