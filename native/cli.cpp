// tmesh: command-line front end of the T-mesh layout pipeline.
//   tmesh info FILE [--json]                  validation report and statistics
//   tmesh layout FILE --out DIR [--until S]   run the pipeline and write DIR/layout.json (and stage files)
// Exit codes: 0 success, 2 bad input or usage (message on stderr), 1 internal failure, 3 cancelled.

#include "tmesh/pipeline.h"

#include <CLI/CLI.hpp>

#include <iostream>

namespace {

struct CommonArgs {
  std::string input;
  bool reject = false;
  bool triangulate = false;
  double sharpAngle = 35.0;
  int reorderMinTriangles = tmesh::MeshOptions{}.reorderMinTriangles;
  int minTriangles = tmesh::MeshOptions{}.minTriangles;
  std::string remesh = tmesh::remeshPolicyName(tmesh::MeshOptions{}.remesh);
  double remeshEdgeLength = tmesh::MeshOptions{}.remeshEdgeLength;
  double ridgeThreshold = tmesh::FeatureOptions{}.ridgeThreshold;
  double curvatureRadius = tmesh::FeatureOptions{}.curvatureRadius;
  double salientWeight = tmesh::CrossFieldOptions{}.salientWeight;
  int minSharpComponent = tmesh::FeatureOptions{}.minSharpComponentEdges;
  double unit = tmesh::ParametrizationOptions{}.unitInEdgeLengths;
  int maxStiffening = tmesh::ParametrizationOptions{}.maxStiffeningIterations;
  double stiffeningMinGain = tmesh::ParametrizationOptions{}.stiffeningMinGain;
  double maxAspect = tmesh::OptimizationOptions{}.maxAspect;
  double maxError = tmesh::OptimizationOptions{}.maxError;
  double penaltyWeight = tmesh::OptimizationOptions{}.penaltyWeight;
  int fitLevel = tmesh::FitOptions{}.controlLevel;
  bool align = tmesh::AlignmentOptions{}.enabled;
  double alignAspect = tmesh::AlignmentOptions{}.minAspect;
  bool quiet = false;
};

void addCommon(CLI::App* app, CommonArgs& args) {
  app->add_option("FILE", args.input, "input mesh (.obj, .off, .ply, .stl)")->required();
  app->add_flag("--reject", args.reject,
                "reject degenerate triangles, duplicate vertices/faces, unreferenced vertices, non-manifold edges "
                "and vertices and flipped triangles instead of repairing a copy");
  app->add_flag("--triangulate", args.triangulate, "fan-triangulate polygons instead of rejecting them");
  app->add_option("--reorder-min-triangles", args.reorderMinTriangles,
                  "re-index meshes with at least this many triangles for memory locality (< 0: never)")
      ->capture_default_str();
  app->add_option("--min-triangles", args.minTriangles,
                  "refine a copy of a coarser mesh (midpoint subdivision) until it has this many triangles (0: never)")
      ->capture_default_str();
  app->add_option("--remesh", args.remesh,
                  "remesh a copy isotropically, feature curves kept: auto = when more than 5% of the triangles have "
                  "an angle under 5 degrees (a CAD tessellation), always, never")
      ->check(CLI::IsMember({"auto", "always", "never"}))
      ->capture_default_str();
  app->add_option("--remesh-edge-length", args.remeshEdgeLength,
                  "target edge length of a remeshed copy in model units (0: from the area, about 20000 triangles)")
      ->capture_default_str();
  app->add_option("--sharp-angle", args.sharpAngle, "dihedral angle in degrees above which an edge is sharp")
      ->capture_default_str();
  app->add_option("--ridge-threshold", args.ridgeThreshold, "ridge strength threshold for salient vertices (<= 0 off)")
      ->capture_default_str();
  app->add_option("--curvature-radius", args.curvatureRadius,
                  "smallest scale of curvature and ridges, fraction of the bounding diagonal (0: rings only)")
      ->capture_default_str();
  app->add_option("--salient-weight", args.salientWeight, "weight of the alignment to principal directions")
      ->capture_default_str();
  app->add_option("--min-sharp-component", args.minSharpComponent,
                  "drop connected sets of sharp edges with fewer edges than this (noise)")
      ->capture_default_str();
  app->add_option("--unit", args.unit, "fine quad size in mean edge lengths (> 0)")->capture_default_str();
  app->add_option("--max-stiffening", args.maxStiffening, "cap on stiffening iterations")->capture_default_str();
  app->add_option("--stiffening-min-gain", args.stiffeningMinGain,
                  "after 2 stiffening iterations that did not remove this fraction of the bad triangles, try the "
                  "local repair once and stop if it is clean (0: off; systems of 100k unknowns or more only)")
      ->capture_default_str();
  app->add_option("--max-aspect", args.maxAspect,
                  "T-mesh optimization: bound on the patch aspect ratio (penalty above it; <= 0 off)")
      ->capture_default_str();
  app->add_option("--max-error", args.maxError,
                  "T-mesh optimization: bound on the patch approximation error, fraction of the bounding diagonal "
                  "(<= 0 off)")
      ->capture_default_str();
  app->add_option("--penalty-weight", args.penaltyWeight,
                  "T-mesh optimization: weight k of the bound penalties 1 + k t^3 (larger: the bounds hold closer)")
      ->capture_default_str();
  app->add_option("--fit-level", args.fitLevel,
                  "surface fit: 0 = the T-mesh is the control mesh, 1 = its first Catmull-Clark refinement")
      ->capture_default_str();
  app->add_flag("--align,!--no-align", args.align,
                "singularity alignment (Section 6): solve the parametrization again with near-miss singularity pairs "
                "on common parametric lines")
      ->capture_default_str();
  app->add_option("--align-aspect", args.alignAspect,
                  "singularity alignment: smallest aspect ratio distance / mismatch of an aligned pair (>= 1)")
      ->capture_default_str();
  app->add_flag("-q,--quiet", args.quiet, "print nothing but errors");
}

tmesh::PipelineOptions makeOptions(const CommonArgs& args) {
  tmesh::PipelineOptions o;
  o.mesh.repair = args.reject ? tmesh::RepairPolicy::Reject : tmesh::RepairPolicy::Repair;
  o.mesh.sharpAngleDegrees = args.sharpAngle;
  o.mesh.reorderMinTriangles = args.reorderMinTriangles;
  o.mesh.minTriangles = args.minTriangles;
  o.mesh.remesh = tmesh::parseRemeshPolicy(args.remesh);
  o.mesh.remeshEdgeLength = args.remeshEdgeLength;
  o.features.sharpAngleDegrees = args.sharpAngle;
  o.features.ridgeThreshold = args.ridgeThreshold;
  o.features.curvatureRadius = args.curvatureRadius;
  o.field.salientWeight = args.salientWeight;
  o.features.minSharpComponentEdges = args.minSharpComponent;
  o.param.unitInEdgeLengths = args.unit;
  o.param.maxStiffeningIterations = args.maxStiffening;
  o.param.stiffeningMinGain = args.stiffeningMinGain;
  o.optimize.maxAspect = args.maxAspect;
  o.optimize.maxError = args.maxError;
  o.optimize.penaltyWeight = args.penaltyWeight;
  o.fit.controlLevel = args.fitLevel;
  o.align.enabled = args.align;
  o.align.minAspect = args.alignAspect;
  return o;
}

tmesh::LayoutResult runOn(const CommonArgs& args, const tmesh::PipelineOptions& options) {
  tmesh::RowMatrixXd V;
  std::vector<std::vector<int>> polygons;
  tmesh::readMeshFile(args.input, V, polygons);
  tmesh::RowMatrixXi F = tmesh::trianglesFromPolygons(polygons, args.triangulate);
  tmesh::ProgressCallback progress;
  if (!args.quiet) {
    progress = [last = std::string()](std::string_view stage, double fraction) mutable {
      if (stage != last) {
        std::cerr << "[tmesh] " << stage << "\n";
        last = std::string(stage);
      }
      return true;
    };
  }
  return tmesh::runPipeline(V, F, options, tmesh::RowMatrixXi(0, 2), progress);
}

} // namespace

int main(int argc, char** argv) {
  CLI::App app{"tmesh: feature-aligned T-mesh patch layouts (Myles et al. 2010)"};
  app.require_subcommand(1);

  CommonArgs infoArgs;
  bool json = false;
  auto* info = app.add_subcommand("info", "validate a mesh and print its statistics");
  addCommon(info, infoArgs);
  info->add_flag("--json", json, "print the statistics as JSON");

  CommonArgs layoutArgs;
  std::string outDir, until;
  auto* layout = app.add_subcommand("layout", "run the pipeline and write DIR/layout.json");
  addCommon(layout, layoutArgs);
  layout->add_option("--out", outDir, "output folder")->required();
  layout->add_option("--until", until,
                     "last stage: info, field, param, align, tmesh, optimize, fit (default: all implemented)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }

  try {
    if (*info) {
      auto options = makeOptions(infoArgs);
      options.until = tmesh::Stage::Info;
      auto result = runOn(infoArgs, options);
      if (json) std::cout << tmesh::layoutJson(result)["stats"].dump(2) << "\n";
      else std::cout << tmesh::formatReport(result);
      for (const auto& w : result.warnings)
        if (json) std::cerr << "warning: " << w << "\n";
    } else {
      auto options = makeOptions(layoutArgs);
      if (!until.empty()) options.until = tmesh::parseStage(until);
      auto result = runOn(layoutArgs, options);
      tmesh::writeLayoutFiles(result, outDir);
      if (!layoutArgs.quiet) std::cout << tmesh::formatReport(result) << "wrote " << outDir << "/layout.json\n";
    }
  } catch (const tmesh::InvalidInput& e) {
    std::cerr << "tmesh: error: " << e.what() << "\n";
    return 2;
  } catch (const tmesh::Cancelled& e) {
    std::cerr << "tmesh: " << e.what() << "\n";
    return 3;
  } catch (const std::exception& e) {
    std::cerr << "tmesh: internal failure: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
