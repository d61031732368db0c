#pragma once
/// Resource limits checked before the expensive stages, so that an option asking for an absurd resolution gives a
/// clear InvalidInput instead of an out-of-memory kill.
///
/// The fine quad mesh has about (surface area) * h^2 quads, h = 1 / (unitInEdgeLengths * mean edge length) the
/// parametric scale (parametrization.h): one quad per unit square of the parametric domain. On a mesh of
/// equilateral triangles at the default unit 1 that is about 0.43 quads per triangle (fandisk: 6258 estimated,
/// 5318 extracted). Peak memory of the quad extraction and the T-mesh construction is about 1.2 KiB per fine quad
/// (sculpt at unit 0.1: 288k quads, 331 MB), so the default limit of 5 million quads is about 6 GB.

#include "tmesh/mesh.h"
#include "tmesh/parametrization.h"

namespace tmesh {

/// Default cap on the estimated number of fine quads (checkResolution).
inline constexpr double kDefaultMaxFineQuads = 5e6;

/// Measured peak resident memory per fine quad in bytes (used only to word the error message).
inline constexpr double kBytesPerFineQuad = 1200.0;

/// Estimated number of fine quads: mesh.stats.area * h^2 with h = 1 / (options.unitInEdgeLengths *
/// mesh.stats.meanEdgeLength). +inf when h^2 overflows; throws InvalidInput for a unit that is not a positive
/// finite number, or a mesh without a positive mean edge length.
double estimateFineQuads(const Mesh& mesh, const ParametrizationOptions& options);

/// Throws InvalidInput, naming the estimate, the limit, the memory it would need and the smallest unit that
/// fits, when estimateFineQuads(mesh, options) > maxFineQuads (> 0, or InvalidInput). Cheap: O(1) on a
/// validated mesh; call it after buildMesh and before the field / parametrization stages.
void checkResolution(const Mesh& mesh, const ParametrizationOptions& options,
                     double maxFineQuads = kDefaultMaxFineQuads);

} // namespace tmesh
