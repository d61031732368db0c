#pragma once
/// Smooth surface fit over the T-mesh (the last step of the paper's Section 7, "Fitting T-splines").
///
/// The control mesh is the T-mesh itself: its vertices (T-joints included) are the control points and every patch is
/// one control polygon through its boundary loop (a quad, or an n-gon where T-joints lie on its sides). Its
/// Catmull-Clark limit surface (OpenSubdiv: adaptive feature isolation, bicubic limit stencils) is fitted to the input
/// surface by linear least squares: samples are the fine-quad vertices and centres, each placed on the limit surface
/// at its patch-local (s, t) (a quad patch maps [0, L] x [0, W] onto its ptex face; an n-gon patch is split like its
/// first Catmull-Clark step into n quads around its centre, each mapped bilinearly onto one ptex sub-face). Feature
/// edges of the T-mesh are infinitely sharp creases and the mesh boundary is interpolated, so sharp edges stay
/// sharp. A small umbrella (graph Laplacian) term on the control points keeps the system well posed.
///
/// This is not the paper's T-spline (which keeps the T-joints as T-junctions with knot intervals from the parametric
/// lengths); it is the standard subdivision surface over the same layout, the one Blender's Subdivision Surface
/// modifier shows for the fitted control mesh. After each solve every sample moves to its closest point on the
/// surface (Gauss-Newton within its ptex face) and the fit is solved again at those parameters. Errors are the
/// distances from the samples to the surface (to the closest point within the sample's ptex face, so an upper bound
/// of the distance to the whole surface), relative to the bounding diagonal.

#include "tmesh/errors.h"
#include "tmesh/options.h"
#include "tmesh/quad_mesh.h"
#include "tmesh/tmesh.h"

#include <array>
#include <vector>

namespace tmesh {

/// Defaults: the initialisers; ranges: kFitOptionFields below.
struct FitOptions {
  /// 0: the control mesh is the T-mesh (one polygon per patch). 1: its first Catmull-Clark refinement (all quads,
  /// about four times the control points; the same layout, a closer fit).
  int controlLevel = 1;
  /// Weight of the umbrella term relative to the data term (scaled by the mean diagonal of the data term).
  double smoothing = 1e-3;
  /// Feature edges of the T-mesh become infinitely sharp creases.
  bool sharpFeatures = true;
  /// Uniform Catmull-Clark levels of the preview mesh (limit positions); 0 = no preview mesh.
  int previewLevel = 2;
  /// Feature-adaptive isolation level of the limit evaluation.
  int isolationLevel = 3;
  /// Parameter corrections: after each solve every sample moves to its closest point on the fitted surface within
  /// its ptex face (Gauss-Newton steps, each halved until the distance drops), and the fit is solved again at the
  /// new parameters; the best round is kept.
  int parameterCorrections = 12;
};

/// The range of every numeric FitOptions member.
inline constexpr OptionField<FitOptions> kFitOptionFields[] = {
    {"controlLevel", &FitOptions::controlLevel, OptionRange::closed(0, 1)},
    {"smoothing", &FitOptions::smoothing, OptionRange::atLeast(0)},
    {"previewLevel", &FitOptions::previewLevel, OptionRange::closed(0, 6).withZero("none")},
    {"isolationLevel", &FitOptions::isolationLevel, OptionRange::closed(1, 10)},
    {"parameterCorrections", &FitOptions::parameterCorrections, OptionRange::closed(0, 20)},
};
/// Throws InvalidInput naming the first member outside its range (kFitOptionFields) and its value.
void validate(const FitOptions& options);

struct SurfaceFit {
  /// Fitted control points. Level 0: the T-mesh vertices (same ids), then one point per T-mesh edge that shares
  /// both end points with another edge (split at its middle fine vertex, since a polygon mesh has one edge per vertex
  /// pair). Level 1: the vertices of the refined control mesh (OpenSubdiv's level-1 order).
  RowMatrixXd controlPoints;
  std::vector<std::vector<int>> controlFaces;    ///< control polygons (control point ids)
  std::vector<int> controlFacePatch;             ///< patch of each control polygon (level 0: polygon p = patch p)
  std::vector<std::array<int, 2>> creases;       ///< control edges that are infinitely sharp
  RowMatrixXd previewV;                          ///< preview: uniformly refined mesh, vertices on the limit surface
  RowMatrixXi previewQ;                          ///< preview quads
  std::vector<int> previewPatch;                 ///< patch of each preview quad
  int samples = 0;
  double l2 = 0;   ///< RMS distance of the samples to the surface / bounding diagonal
  double linf = 0; ///< largest distance of a sample to the surface / bounding diagonal
  double seconds = 0;
};

/// Fits the Catmull-Clark limit surface of the T-mesh's control mesh to the fine quads' surface points.
/// Throws InvalidInput for bad options or a T-mesh that does not match the quads, AlgorithmFailure if the solve fails.
SurfaceFit fitSurface(const QuadMesh& quads, const TMesh& tmesh, const FitOptions& options = {},
                      const ProgressCallback& progress = {});

} // namespace tmesh
