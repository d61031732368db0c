#pragma once
/// The whole job: input mesh -> features -> cross-field -> parametrization -> fine quads -> T-mesh.
/// Each stage is a free function in its own header; this runs them in order, times them, and collects the numbers
/// that every front end (CLI, Python, Blender) reports under the same keys.

#include "tmesh/alignment.h"
#include "tmesh/cross_field.h"
#include "tmesh/errors.h"
#include "tmesh/features.h"
#include "tmesh/mesh.h"
#include "tmesh/optimization.h"
#include "tmesh/parametrization.h"
#include "tmesh/quad_mesh.h"
#include "tmesh/surface_fit.h"
#include "tmesh/tmesh.h"

#include <nlohmann/json.hpp>

#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace tmesh {

/// Pipeline stages in order. `Info` is validation and statistics only.
enum class Stage { Info = 0, Field, Param, Align, TMesh, Optimize, Fit };

/// Name used on the command line and in Python ("info", "field", "param", "align", "tmesh", "optimize", "fit").
std::string stageName(Stage stage);
/// Parses a stage name; throws InvalidInput listing the valid names.
Stage parseStage(const std::string& name);
/// The last stage this build implements.
Stage lastImplementedStage();

struct PipelineOptions {
  MeshOptions mesh;            ///< validation and repair
  FeatureOptions features;     ///< sharp edges, curvature, salient ridges
  CrossFieldOptions field;     ///< cross-field
  ParametrizationOptions param; ///< seamless parametrization and the fine quad mesh
  AlignmentOptions align;      ///< singularity alignment (Section 6): the align stage (skipped when disabled)
  TMeshOptions tmesh;          ///< initial T-mesh
  OptimizationOptions optimize; ///< T-mesh optimization (Section 5.3)
  FitOptions fit;              ///< surface fit over the final T-mesh
  std::optional<Stage> until;  ///< last stage to run; unset = every implemented stage
};

/// Validates every stage's options (the validate() beside each struct); throws InvalidInput naming the first option
/// out of range. runPipeline checks each stage's options when the stage runs; front ends call this to check all.
void validate(const PipelineOptions& options);

/// How a coarse input was refined (MeshOptions::minTriangles) or a mesh of slivers remeshed (MeshOptions::remesh)
/// before the field. The refined mesh is what the results
/// refer to: LayoutResult::mesh is built from (V, F), its vertexOrigin / faceOrigin index these rows, and every
/// per-triangle output (patches, UVs, param.obj, layout.json's triangles) is over F's rows.
struct Refinement {
  int levels = 0;                ///< midpoint 1-to-4 subdivisions applied
  bool remeshed = false;         ///< an isotropic remeshing (MeshOptions::remesh) made the copy
  double edgeLength = 0;         ///< the remeshing's target edge length (0: not remeshed)
  RowMatrixXd V;                 ///< the refined mesh's vertices
  RowMatrixXi F;                 ///< the refined mesh's triangles
  std::vector<int> faceOrigin;   ///< #F: the caller's triangle each refined triangle lies in (remeshed: the nearest)
  std::vector<int> vertexOrigin; ///< #V: the caller's vertex, or -1 for a vertex made by the refinement
};

struct LayoutResult;

/// One edge-connected component of a mesh with several, laid out on its own (runPipeline).
struct ComponentPart {
  std::vector<int> callerVertices;      ///< per vertex of the part's input: the caller's vertex
  std::vector<int> callerTriangles;     ///< per triangle of the part's input: the caller's triangle
  RowMatrixXd V;                        ///< the part's input vertices (rows of the validated mesh)
  RowMatrixXi F;                        ///< the part's input triangles
  std::shared_ptr<const LayoutResult> result; ///< the part's own result; null if it could not be laid out
  std::string error;                    ///< why not (empty if laid out)
};

/// Everything the pipeline produced. Stage outputs are present only for the stages that ran. `tmesh` (and
/// `trianglePatches`) always describe the last T-mesh: the initial one after the tmesh stage, the optimized one after
/// the optimize stage.
struct LayoutResult {
  std::vector<Stage> stagesRun;              ///< in order
  Mesh mesh;                                 ///< the validated (possibly repaired, possibly refined) input
  std::optional<Refinement> refinement;      ///< set when a coarse input was refined: the arrays results refer to
  double unitInEdgeLengths = 0;              ///< param stage: the unit the parametrization ran at (the options' unit,
                                             ///<   or a finer one when the coarser one gave no fold-free map)
  std::optional<Features> features;          ///< field stage
  std::optional<CrossField> field;           ///< field stage
  std::optional<Parametrization> param;      ///< param stage
  double paramRepairWork = 0;                ///< param stage: the repairWork of every parametrization it solved
                                             ///<   (finer grids, the solve without features; stats "param_repair_work")
  std::optional<QuadMesh> quads;             ///< param stage: the fine quad mesh (the aligned one after an applied
                                             ///<   alignment)
  std::optional<SingularityAlignment> alignment; ///< align stage: the adjacency graph and the constraints
  std::optional<Parametrization> firstParam; ///< align stage, if applied: the first (unaligned) parametrization
  std::optional<QuadMesh> firstQuads;        ///< align stage, if applied: its fine quads
  std::optional<TMesh> tmesh;                ///< the final T-mesh: the optimized one if the optimize stage ran
  std::optional<TMesh> initialTMesh;         ///< optimize stage: the initial T-mesh it started from
  std::optional<OptimizationStats> optimization; ///< optimize stage
  std::vector<double> patchError;            ///< optimize stage with a geometric error bound: error per patch
  std::optional<SurfaceFit> fit;             ///< fit stage
  std::vector<size_t> stageWarningStart;     ///< per late stage (align, tmesh, optimize, fit): its first warning's index
  std::optional<TrianglePatchMap> trianglePatches; ///< tmesh stage: patch and patch-local (s, t) per mesh triangle
  /// A mesh of several edge-connected components is laid out one component at a time. Then every output above is
  /// the merge of the parts' (ids offset part after part, in this order; `mesh` is the concatenation of the parts'
  /// meshes), the triangles of a part that could not be laid out have patch -1, and stats["parts"] lists each
  /// part's stats. Empty for a mesh of one component.
  std::vector<ComponentPart> parts;
  nlohmann::ordered_json stats;              ///< numbers under the documented keys (docs/layout-format.md), "seconds" per stage
  std::vector<std::string> warnings;         ///< non-fatal problems (repairs, clamped options)
};

/// Runs the pipeline.
/// @param[in] V  #V by 3 vertex positions
/// @param[in] F  #F by 3 triangle corner indices
/// @param[in] userFeatureEdges  #K by 2 vertex pairs (indices into V) marked as hard features by the user
/// Throws InvalidInput (bad mesh/options), AlgorithmFailure (a stage failed) or Cancelled.
LayoutResult runPipeline(const RowMatrixXd& V, const RowMatrixXi& F, const PipelineOptions& options = {},
                         const RowMatrixXi& userFeatureEdges = RowMatrixXi(0, 2),
                         const ProgressCallback& progress = {});

/// Runs the stages from `from` (align, tmesh, optimize or fit) up to options.until again on an earlier result, reusing
/// everything before `from` (mesh, features, field, the first parametrization and its fine quads; from tmesh on the
/// aligned ones; for fit also the final T-mesh, for optimize the initial one). The options of the earlier stages are
/// not looked at. Stats and files are as from a full run with the same options; stats["rerun_from"] names the first
/// stage run again.
/// Throws InvalidInput if `from` is not one of those stages or the earlier result did not reach it.
LayoutResult rerunPipeline(const LayoutResult& previous, const PipelineOptions& options, Stage from,
                           const ProgressCallback& progress = {});

/// Human-readable report: validation warnings and statistics.
std::string formatReport(const LayoutResult& result);

/// The layout.json document (docs/layout-format.md).
nlohmann::ordered_json layoutJson(const LayoutResult& result);

/// Writes DIR/layout.json and the other files of the stages that ran (creates DIR).
void writeLayoutFiles(const LayoutResult& result, const std::string& directory);

/// Peak resident set size of this process in MiB (0 if unknown).
double peakRssMb();

} // namespace tmesh
