// tmesh: command-line front end of the T-mesh layout pipeline.
//   tmesh info FILE [--json]                  validation report and statistics
//   tmesh layout FILE --out DIR [--until S]   run the pipeline and write DIR/layout.json (and stage files)
// Exit codes: 0 success, 2 bad input or usage (message on stderr), 1 internal failure, 3 cancelled.

#include "tmesh/pipeline.h"

#include <CLI/CLI.hpp>

#include <cmath>
#include <iostream>
#include <sstream>

namespace {

struct CommonArgs {
  std::string input;
  bool reject = false;
  bool triangulate = false;
  double sharpAngle = tmesh::MeshOptions{}.sharpAngleDegrees;
  int reorderMinTriangles = tmesh::MeshOptions{}.reorderMinTriangles;
  int minTriangles = tmesh::MeshOptions{}.minTriangles;
  std::string remesh = tmesh::remeshPolicyName(tmesh::MeshOptions{}.remesh);
  double remeshEdgeLength = tmesh::MeshOptions{}.remeshEdgeLength;
  bool featureCurves = tmesh::FeatureOptions{}.featureCurves;
  double ridgeThreshold = tmesh::FeatureOptions{}.ridgeThreshold;
  double curvatureRadius = tmesh::FeatureOptions{}.curvatureRadius;
  double salientWeight = tmesh::CrossFieldOptions{}.salientWeight;
  int minSharpComponent = tmesh::FeatureOptions{}.minSharpComponentEdges;
  double minSharpContrast = tmesh::FeatureOptions{}.minSharpContrast;
  double unit = tmesh::ParametrizationOptions{}.unitInEdgeLengths;
  int maxStiffening = tmesh::ParametrizationOptions{}.maxStiffeningIterations;
  double stiffeningMinGain = tmesh::ParametrizationOptions{}.stiffeningMinGain;
  double maxRepairWork = tmesh::ParametrizationOptions{}.maxRepairWork;
  double maxAspect = tmesh::OptimizationOptions{}.maxAspect;
  double maxError = tmesh::OptimizationOptions{}.maxError;
  double maxPatchArea = tmesh::OptimizationOptions{}.maxPatchArea;
  int targetPatches = tmesh::OptimizationOptions{}.targetPatches;
  double penaltyWeight = tmesh::OptimizationOptions{}.penaltyWeight;
  int fitLevel = tmesh::FitOptions{}.controlLevel;
  bool align = tmesh::AlignmentOptions{}.enabled;
  double alignAspect = tmesh::AlignmentOptions{}.minAspect;
  bool quiet = false;
};

std::string str(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

/// A numeric option of one of the stages' range tables (options.h): its valid values are appended to the help and
/// checked when the command line is parsed (a usage error, exit code 2).
template <class T, class Options>
void addRanged(CLI::App* app, const std::string& flag, T& value, const std::string& help,
               const tmesh::OptionField<Options>& field) {
  const tmesh::OptionRange range = field.range;
  const bool bounded = std::isfinite(range.min) || std::isfinite(range.max) || range.zero;
  CLI::Validator inRange(
      [range](std::string& text) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(text, v)) return {}; // not a number: the conversion reports it
        return range.contains(v) ? std::string() : "must be " + range.describe() + ", got " + text;
      },
      "", "range");
  app->add_option(flag, value, bounded ? help + "; valid: " + range.describe() : help)
      ->check(inRange)
      ->capture_default_str();
}

void addMeshOptions(CLI::App* app, CommonArgs& args) {
  using tmesh::kMeshOptionFields;
  using tmesh::MeshOptions;
  using tmesh::optionField;
  app->add_option("FILE", args.input, "input mesh (.obj, .off, .ply, .stl)")->required();
  app->add_flag("--reject", args.reject,
                "reject degenerate triangles, duplicate vertices/faces, unreferenced vertices, non-manifold edges "
                "and vertices and flipped triangles instead of repairing a copy");
  app->add_flag("--triangulate", args.triangulate, "fan-triangulate polygons instead of rejecting them");
  addRanged(app, "--reorder-min-triangles", args.reorderMinTriangles,
            "re-index meshes with at least this many triangles into an order of their geometry (the same layout whatever the caller's order, memory locality; < 0: never)",
            optionField(kMeshOptionFields, &MeshOptions::reorderMinTriangles));
  addRanged(app, "--min-triangles", args.minTriangles,
            "refine a copy of a coarser mesh (midpoint subdivision) until it has this many triangles",
            optionField(kMeshOptionFields, &MeshOptions::minTriangles));
  app->add_option("--remesh", args.remesh,
                  "remesh a copy isotropically, feature curves kept: auto = when more than " +
                      str(100 * MeshOptions::kSliverShare) + "% of the triangles have an angle under " +
                      str(MeshOptions::kSliverAngleDegrees) +
                      " degrees (a CAD tessellation), or after a layout of the given triangles that fails or leaves "
                      "holes; always; never")
      ->check(CLI::IsMember({"auto", "always", "never"}))
      ->capture_default_str();
  addRanged(app, "--remesh-edge-length", args.remeshEdgeLength,
            "target edge length of a remeshed copy in model units (0: from the area, about " +
                std::to_string(MeshOptions::kRemeshMinTriangles) + " triangles)",
            optionField(kMeshOptionFields, &MeshOptions::remeshEdgeLength));
  addRanged(app, "--sharp-angle", args.sharpAngle, "dihedral angle in degrees above which an edge is sharp",
            optionField(kMeshOptionFields, &MeshOptions::sharpAngleDegrees));
}

void addStageOptions(CLI::App* app, CommonArgs& args) {
  using namespace tmesh;
  app->add_flag("--feature-curves,!--no-feature-curves", args.featureCurves,
                "sharp and marked edges are feature curves the patches follow (off: only boundaries and salient "
                "ridges; the layout turns them off itself when no fold-free map follows them)")
      ->capture_default_str();
  addRanged(app, "--ridge-threshold", args.ridgeThreshold, "ridge strength threshold for salient vertices",
            optionField(kFeatureOptionFields, &FeatureOptions::ridgeThreshold));
  addRanged(app, "--curvature-radius", args.curvatureRadius,
            "smallest scale of curvature and ridges, fraction of the bounding diagonal",
            optionField(kFeatureOptionFields, &FeatureOptions::curvatureRadius));
  addRanged(app, "--salient-weight", args.salientWeight, "weight of the alignment to principal directions",
            optionField(kCrossFieldOptionFields, &CrossFieldOptions::salientWeight));
  addRanged(app, "--min-sharp-component", args.minSharpComponent,
            "drop connected sets of sharp edges with fewer edges than this (noise)",
            optionField(kFeatureOptionFields, &FeatureOptions::minSharpComponentEdges));
  addRanged(app, "--min-sharp-contrast", args.minSharpContrast,
            "keep a set of sharp edges only where it bends this many times more than the surface around it",
            optionField(kFeatureOptionFields, &FeatureOptions::minSharpContrast));
  addRanged(app, "--unit", args.unit, "fine quad size in mean edge lengths",
            optionField(kParametrizationOptionFields, &ParametrizationOptions::unitInEdgeLengths));
  addRanged(app, "--max-stiffening", args.maxStiffening, "cap on stiffening iterations",
            optionField(kParametrizationOptionFields, &ParametrizationOptions::maxStiffeningIterations));
  const ParametrizationOptions param;
  addRanged(app, "--stiffening-min-gain", args.stiffeningMinGain,
            "after " + std::to_string(param.plateauRepairPatience) +
                " stiffening iterations that did not remove this fraction of the bad triangles, try the local "
                "repair once and stop if it is clean (systems of " +
                std::to_string(param.plateauRepairMinUnknowns) + " unknowns or more only)",
            optionField(kParametrizationOptionFields, &ParametrizationOptions::stiffeningMinGain));
  addRanged(app, "--max-repair-work", args.maxRepairWork,
            "budget of the parametrization's flip repair, in evaluations of the whole mesh's untangling energy: once "
            "spent, a folded map whose fine quads close over its flips is kept instead of further fallbacks",
            optionField(kParametrizationOptionFields, &ParametrizationOptions::maxRepairWork));
  addRanged(app, "--max-aspect", args.maxAspect,
            "T-mesh optimization: bound on the patch aspect ratio (penalty above it)",
            optionField(kOptimizationOptionFields, &OptimizationOptions::maxAspect));
  addRanged(app, "--max-error", args.maxError,
            "T-mesh optimization: bound on the patch approximation error, fraction of the bounding diagonal",
            optionField(kOptimizationOptionFields, &OptimizationOptions::maxError));
  addRanged(app, "--target-patches", args.targetPatches,
            "T-mesh optimization: at most this many patches, as close to it as the bound's rescaling finds (more "
            "only where the layout needs them): patches of at most the surface area / N, rescaled",
            optionField(kOptimizationOptionFields, &OptimizationOptions::targetPatches));
  addRanged(app, "--max-patch-area", args.maxPatchArea,
            "T-mesh optimization: bound on a patch's area, model units squared",
            optionField(kOptimizationOptionFields, &OptimizationOptions::maxPatchArea));
  addRanged(app, "--penalty-weight", args.penaltyWeight,
            "T-mesh optimization: weight k of the bound penalties 1 + k t^3 (larger: the bounds hold closer)",
            optionField(kOptimizationOptionFields, &OptimizationOptions::penaltyWeight));
  addRanged(app, "--fit-level", args.fitLevel,
            "surface fit: 0 = the T-mesh is the control mesh, 1 = its first Catmull-Clark refinement",
            optionField(kFitOptionFields, &FitOptions::controlLevel));
  app->add_flag("--align,!--no-align", args.align,
                "singularity alignment (Section 6): solve the parametrization again with near-miss singularity pairs "
                "on common parametric lines")
      ->capture_default_str();
  addRanged(app, "--align-aspect", args.alignAspect,
            "singularity alignment: smallest aspect ratio distance / mismatch of an aligned pair",
            optionField(kAlignmentOptionFields, &AlignmentOptions::minAspect));
  app->add_flag("-q,--quiet", args.quiet, "print nothing but errors");
}

void addCommon(CLI::App* app, CommonArgs& args) {
  addMeshOptions(app, args);
  addStageOptions(app, args);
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
  o.features.featureCurves = args.featureCurves;
  o.features.ridgeThreshold = args.ridgeThreshold;
  o.features.curvatureRadius = args.curvatureRadius;
  o.field.salientWeight = args.salientWeight;
  o.features.minSharpComponentEdges = args.minSharpComponent;
  o.features.minSharpContrast = args.minSharpContrast;
  o.param.unitInEdgeLengths = args.unit;
  o.param.maxStiffeningIterations = args.maxStiffening;
  o.param.stiffeningMinGain = args.stiffeningMinGain;
  o.param.maxRepairWork = args.maxRepairWork;
  o.optimize.maxAspect = args.maxAspect;
  o.optimize.maxError = args.maxError;
  o.optimize.maxPatchArea = args.maxPatchArea;
  o.optimize.targetPatches = args.targetPatches;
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
