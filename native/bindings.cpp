// Python bindings: one entry point, run(vertices, triangles, options, feature_edges, progress) -> Result.
// Converts and forwards only; all logic lives in the native library.

#include "tmesh/pipeline.h"

#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cctype>
#include <limits>
#include <memory>

namespace py = pybind11;
using namespace tmesh;

namespace {

template <typename T>
using CArray = py::array_t<T, py::array::c_style | py::array::forcecast>;

/// Copies an (N, cols) numpy array into an owned row-major matrix, checking the shape once here.
template <typename Matrix, typename T>
Matrix toMatrix(const py::handle& obj, int cols, const char* name) {
  auto arr = CArray<T>::ensure(obj);
  if (!arr) throw InvalidInput(std::string(name) + " must be a numeric array");
  if (arr.ndim() != 2 || arr.shape(1) != cols) {
    std::string shape = "(";
    for (py::ssize_t i = 0; i < arr.ndim(); ++i) shape += (i ? ", " : "") + std::to_string(arr.shape(i));
    if (arr.ndim() == 1) shape += ",";
    shape += ")";
    throw InvalidInput(std::string(name) + " must have shape (N, " + std::to_string(cols) + "), got " + shape);
  }
  Matrix m(arr.shape(0), cols);
  std::copy(arr.data(), arr.data() + arr.size(), m.data());
  return m;
}

template <typename T>
py::array_t<T> toArray(const T* data, py::ssize_t rows, py::ssize_t cols) {
  py::array_t<T> a(cols > 0 ? std::vector<py::ssize_t>{rows, cols} : std::vector<py::ssize_t>{rows});
  std::copy(data, data + rows * std::max<py::ssize_t>(cols, 1), a.mutable_data());
  return a;
}

py::object jsonToPython(const nlohmann::ordered_json& j) { return py::module_::import("json").attr("loads")(j.dump()); }

/// The Python-facing result: stats/report/JSON plus arrays in the caller's indexing.
/// A Python progress(stage, fraction) callable as a native callback (takes the GIL; None or True = go on).
ProgressCallback progressCallback(const std::optional<py::function>& progress) {
  if (!progress) return {};
  py::function fn = *progress;
  return [fn](std::string_view stage, double fraction) {
    py::gil_scoped_acquire gil;
    py::object r = fn(std::string(stage), fraction);
    return r.is_none() ? true : r.cast<bool>();
  };
}

struct PyResult {
  std::shared_ptr<LayoutResult> result;
  int inputVertices = 0;
  int inputTriangles = 0;

  py::object stats() const { return jsonToPython(result->stats); }
  std::vector<std::string> stages() const {
    std::vector<std::string> out;
    for (Stage s : result->stagesRun) out.push_back(stageName(s));
    return out;
  }
  py::object featureEdges() const {
    if (!result->features) return py::none();
    const Mesh& m = result->mesh;
    std::vector<int> pairs;
    for (int e : result->features->featureEdges) {
      auto h = m.om.halfedge_handle(m.om.edge_handle(e), 0);
      pairs.push_back(m.vertexOrigin[m.om.from_vertex_handle(h).idx()]);
      pairs.push_back(m.vertexOrigin[m.om.to_vertex_handle(h).idx()]);
    }
    return toArray<int>(pairs.data(), py::ssize_t(pairs.size() / 2), 2);
  }
  py::object singularVertices() const {
    if (!result->field) return py::none();
    std::vector<int> v;
    for (const auto& s : result->field->singularities) v.push_back(result->mesh.vertexOrigin[s.vertex]);
    return toArray<int>(v.data(), py::ssize_t(v.size()), 0);
  }
  /// Per caller triangle: mesh face or -1 (dropped by repair).
  std::vector<int> meshFaceOfInput() const {
    std::vector<int> out(inputTriangles, -1);
    const auto& origin = result->mesh.faceOrigin;
    for (size_t f = 0; f < origin.size(); ++f) out[origin[f]] = int(f);
    return out;
  }
  /// Per-corner (M*3, 2) array in the caller's triangle order; NaN for triangles dropped by repair.
  py::object perCorner(const RowMatrixXd& values) const {
    std::vector<double> out(size_t(inputTriangles) * 6, std::numeric_limits<double>::quiet_NaN());
    auto meshFace = meshFaceOfInput();
    for (int t = 0; t < inputTriangles; ++t) {
      int f = meshFace[t];
      if (f < 0) continue;
      for (int k = 0; k < 3; ++k)
        for (int c = 0; c < 2; ++c) out[size_t(6 * t + 2 * k + c)] = values(3 * f + k, c);
    }
    return toArray<double>(out.data(), py::ssize_t(inputTriangles) * 3, 2);
  }
  py::object cornerUv() const { return result->param ? perCorner(result->param->uv) : py::none(); }
  py::object cornerPatchUv() const {
    return result->trianglePatches ? perCorner(result->trianglePatches->st) : py::none();
  }
  py::object trianglePatch() const {
    if (!result->trianglePatches) return py::none();
    std::vector<int> out(inputTriangles, -1);
    auto meshFace = meshFaceOfInput();
    for (int t = 0; t < inputTriangles; ++t)
      if (meshFace[t] >= 0) out[t] = result->trianglePatches->patch[meshFace[t]];
    return toArray<int>(out.data(), inputTriangles, 0);
  }
  py::object patchSizes() const {
    if (!result->tmesh) return py::none();
    std::vector<double> out;
    for (const auto& p : result->tmesh->patches) out.push_back(p.length), out.push_back(p.width);
    return toArray<double>(out.data(), py::ssize_t(result->tmesh->patches.size()), 2);
  }
  py::object quadVertices() const {
    if (!result->quads) return py::none();
    return toArray<double>(result->quads->V.data(), result->quads->V.rows(), 3);
  }
  py::object quadFaces() const {
    if (!result->quads) return py::none();
    return toArray<int>(result->quads->Q.data(), result->quads->Q.rows(), 4);
  }
  /// Per fine quad: the triangle holding its centre, in the caller's (or the refined mesh's) triangle order.
  py::object quadTriangle() const {
    if (!result->quads) return py::none();
    const auto& origin = result->mesh.faceOrigin;
    std::vector<int> out;
    for (Eigen::Index q = 0; q < result->quads->quadFace.size(); ++q) out.push_back(origin[result->quads->quadFace[q]]);
    return toArray<int>(out.data(), py::ssize_t(out.size()), 0);
  }
  py::object fitControlPoints() const {
    if (!result->fit) return py::none();
    const RowMatrixXd& P = result->fit->controlPoints;
    return toArray<double>(P.data(), P.rows(), 3);
  }
  py::object fitFaces() const {
    if (!result->fit) return py::none();
    return py::cast(result->fit->controlFaces);
  }
  py::object fitFacePatch() const {
    if (!result->fit) return py::none();
    const auto& fp = result->fit->controlFacePatch;
    return toArray<int>(fp.data(), py::ssize_t(fp.size()), 0);
  }
  py::object fitCreases() const {
    if (!result->fit) return py::none();
    std::vector<int> pairs;
    for (const auto& c : result->fit->creases) pairs.push_back(c[0]), pairs.push_back(c[1]);
    return toArray<int>(pairs.data(), py::ssize_t(result->fit->creases.size()), 2);
  }
  py::object quadPatch() const {
    if (!result->tmesh) return py::none();
    std::vector<int> out;
    for (const auto& q : result->tmesh->quadPatch) out.push_back(q.patch);
    return toArray<int>(out.data(), py::ssize_t(out.size()), 0);
  }
  /// Per fine quad corner (row 4 q + c): its patch-local (s, t), in the units of patch_sizes (NaN outside a patch).
  py::object quadPatchSt() const {
    if (!result->tmesh) return py::none();
    constexpr int P[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
    std::vector<double> out;
    for (const auto& q : result->tmesh->quadPatch)
      for (int c = 0; c < 4; ++c) {
        const int* corner = P[((c - q.rotation) % 4 + 4) % 4];
        const double nan = std::numeric_limits<double>::quiet_NaN();
        out.push_back(q.patch >= 0 ? q.s + corner[0] : nan);
        out.push_back(q.patch >= 0 ? q.t + corner[1] : nan);
      }
    return toArray<double>(out.data(), py::ssize_t(out.size() / 2), 2);
  }
  /// The refined mesh the per-triangle arrays refer to (a coarse input is refined: LayoutResult::refinement).
  py::object refinedVertices() const {
    if (!result->refinement) return py::none();
    const RowMatrixXd& V = result->refinement->V;
    return toArray<double>(V.data(), V.rows(), 3);
  }
  py::object refinedTriangles() const {
    if (!result->refinement) return py::none();
    const RowMatrixXi& F = result->refinement->F;
    return toArray<int>(F.data(), F.rows(), 3);
  }
  py::object refinedTriangleOrigin() const {
    if (!result->refinement) return py::none();
    const auto& o = result->refinement->faceOrigin;
    return toArray<int>(o.data(), py::ssize_t(o.size()), 0);
  }
  py::object refinedVertexOrigin() const {
    if (!result->refinement) return py::none();
    const auto& o = result->refinement->vertexOrigin;
    return toArray<int>(o.data(), py::ssize_t(o.size()), 0);
  }
  /// Sets the sizes of the caller's arrays: the input's, or the refined mesh's when the input was refined.
  void setInputSizes(int vertices, int triangles) {
    inputVertices = result->refinement ? int(result->refinement->V.rows()) : vertices;
    inputTriangles = result->refinement ? int(result->refinement->F.rows()) : triangles;
  }
  py::object singularIndices() const {
    if (!result->field) return py::none();
    std::vector<double> v;
    for (const auto& s : result->field->singularities) v.push_back(s.quarterIndex / 4.0);
    return toArray<double>(v.data(), py::ssize_t(v.size()), 0);
  }
};

/// The exception types, each its own Python exception (invalid input a ValueError).
void bindExceptions(py::module_& m) {
  auto invalid = py::register_exception<InvalidInput>(m, "InvalidInputError", PyExc_ValueError);
  py::register_exception<AlgorithmFailure>(m, "AlgorithmError", PyExc_RuntimeError);
  py::register_exception<Cancelled>(m, "CancelledError", PyExc_Exception);
  (void)invalid;
}

/// camelCase -> snake_case: the Python name of an options member (unitInEdgeLengths -> unit_in_edge_lengths).
std::string snakeCase(const char* name) {
  std::string out;
  for (const char* c = name; *c; ++c) {
    const unsigned char u = static_cast<unsigned char>(*c);
    if (std::isupper(u)) out += '_', out += char(std::tolower(u));
    else out += *c;
  }
  return out;
}

/// Every numeric member of the range table as a read-write property (documented with its range and default), and
/// validate(), which raises InvalidInputError naming the first member out of range.
template <class Options, std::size_t N>
void bindFields(py::class_<Options>& cls, const OptionField<Options> (&fields)[N]) {
  for (const OptionField<Options>& f : fields) {
    const std::string def = f.isInteger() ? std::to_string(int(f.defaultValue()))
                                          : py::repr(py::float_(f.defaultValue())).cast<std::string>();
    const std::string doc = f.range.describe() + "; default " + def;
    if (f.real) {
      double Options::*m = f.real;
      cls.def_property(
          snakeCase(f.name).c_str(), [m](const Options& o) { return o.*m; }, [m](Options& o, double v) { o.*m = v; },
          doc.c_str());
    } else {
      int Options::*m = f.integer;
      cls.def_property(
          snakeCase(f.name).c_str(), [m](const Options& o) { return o.*m; }, [m](Options& o, int v) { o.*m = v; },
          doc.c_str());
    }
  }
  cls.def(
      "validate", [](const Options& o) { validate(o); },
      "raises InvalidInputError naming the first option out of its range (option_ranges()) and its value");
}

/// {snake_case name: {default, min, max, min_open, max_open, zero, integer, text}} of one range table.
template <class Options, std::size_t N>
py::dict rangeDict(const OptionField<Options> (&fields)[N]) {
  py::dict out;
  for (const OptionField<Options>& f : fields) {
    py::dict d;
    if (f.isInteger()) d["default"] = py::int_(int(f.defaultValue()));
    else d["default"] = py::float_(f.defaultValue());
    d["min"] = f.range.min;
    d["max"] = f.range.max;
    d["min_open"] = f.range.minOpen;
    d["max_open"] = f.range.maxOpen;
    d["zero"] = f.range.zero ? py::object(py::str(f.range.zero)) : py::object(py::none());
    d["integer"] = f.isInteger();
    d["text"] = f.range.describe();
    out[py::str(snakeCase(f.name))] = d;
  }
  return out;
}

/// option_ranges(): the range tables of native/include/tmesh/*.h, per group of Options.
void bindOptionRanges(py::module_& m) {
  m.def(
      "option_ranges",
      [] {
        py::dict out;
        out["mesh"] = rangeDict(kMeshOptionFields);
        out["features"] = rangeDict(kFeatureOptionFields);
        out["field"] = rangeDict(kCrossFieldOptionFields);
        out["param"] = rangeDict(kParametrizationOptionFields);
        out["align"] = rangeDict(kAlignmentOptionFields);
        out["tmesh"] = rangeDict(kTMeshOptionFields);
        out["optimize"] = rangeDict(kOptimizationOptionFields);
        out["fit"] = rangeDict(kFitOptionFields);
        return out;
      },
      "{group: {option: {'default', 'min', 'max', 'min_open', 'max_open', 'zero', 'integer', 'text'}}} for every "
      "numeric option of Options.<group>: its default, its valid range (the finite values in [min, max], an end "
      "open when flagged, and 0 too when 'zero' names what 0 means, e.g. 'off') and that range in words. The one "
      "source of the ranges: validate(), the CLI and the add-on read it.");
}

/// MeshOptions, with the repair and remesh policies as a bool and a name.
void bindMeshOptions(py::module_& m) {
  py::class_<MeshOptions> cls(m, "MeshOptions");
  cls.def(py::init<>())
      .def_property(
          "repair", [](const MeshOptions& o) { return o.repair == RepairPolicy::Repair; },
          [](MeshOptions& o, bool v) { o.repair = v ? RepairPolicy::Repair : RepairPolicy::Reject; },
          "repair degenerate/duplicate/unreferenced elements on a copy (True) or reject them (False)")
      .def_property(
          "remesh", [](const MeshOptions& o) { return std::string(remeshPolicyName(o.remesh)); },
          [](MeshOptions& o, const std::string& v) { o.remesh = parseRemeshPolicy(v); },
          "'auto' (remesh a copy of a mesh of slivers), 'always' or 'never'")
      .def_readonly_static("sliver_angle_degrees", &MeshOptions::kSliverAngleDegrees)
      .def_readonly_static("sliver_share", &MeshOptions::kSliverShare)
      .def_readonly_static("remesh_min_triangles", &MeshOptions::kRemeshMinTriangles);
  bindFields(cls, kMeshOptionFields);
}

/// FeatureOptions with its fields read-write.
void bindFeatureOptions(py::module_& m) {
  py::class_<FeatureOptions> cls(m, "FeatureOptions");
  cls.def(py::init<>()).def_readwrite("feature_curves", &FeatureOptions::featureCurves);
  bindFields(cls, kFeatureOptionFields);
}

/// CrossFieldOptions with its fields read-write.
void bindCrossFieldOptions(py::module_& m) {
  py::class_<CrossFieldOptions> cls(m, "CrossFieldOptions");
  cls.def(py::init<>()).def_readwrite("hard_feature_alignment", &CrossFieldOptions::hardFeatureAlignment);
  bindFields(cls, kCrossFieldOptionFields);
}

/// ParametrizationOptions with its fields read-write.
void bindParametrizationOptions(py::module_& m) {
  py::class_<ParametrizationOptions> cls(m, "ParametrizationOptions");
  cls.def(py::init<>())
      .def_readwrite("local_repair", &ParametrizationOptions::localRepair)
      .def_readwrite("merge_close_singularities", &ParametrizationOptions::mergeCloseSingularities)
      .def_readwrite("move_cones_onto_features", &ParametrizationOptions::moveConesOntoFeatures);
  bindFields(cls, kParametrizationOptionFields);
}

/// AlignmentOptions with its fields read-write.
void bindAlignmentOptions(py::module_& m) {
  py::class_<AlignmentOptions> cls(m, "AlignmentOptions");
  cls.def(py::init<>())
      .def_readwrite("enabled", &AlignmentOptions::enabled)
      .def_readwrite("respect_features", &AlignmentOptions::respectFeatures);
  bindFields(cls, kAlignmentOptionFields);
}

/// TMeshOptions with its fields read-write.
void bindTMeshOptions(py::module_& m) {
  py::class_<TMeshOptions> cls(m, "TMeshOptions");
  cls.def(py::init<>())
      .def_readwrite("close_holes", &TMeshOptions::closeHoles)
      .def_readwrite("regularize", &TMeshOptions::regularize);
  bindFields(cls, kTMeshOptionFields);
}

/// OptimizationOptions with its fields read-write.
void bindOptimizationOptions(py::module_& m) {
  py::class_<OptimizationOptions> cls(m, "OptimizationOptions");
  cls.def(py::init<>())
      .def_readwrite("refine", &OptimizationOptions::refine)
      .def_readwrite("extend", &OptimizationOptions::extend)
      .def_readwrite("relocate", &OptimizationOptions::relocate)
      .def_readwrite("area_is_target", &OptimizationOptions::areaIsTarget);
  bindFields(cls, kOptimizationOptionFields);
}

/// FitOptions with its fields read-write.
void bindFitOptions(py::module_& m) {
  py::class_<FitOptions> cls(m, "FitOptions");
  cls.def(py::init<>()).def_readwrite("sharp_features", &FitOptions::sharpFeatures);
  bindFields(cls, kFitOptionFields);
}

/// PipelineOptions as Options: one options struct per stage, and the last stage to run.
void bindPipelineOptions(py::module_& m) {
  py::class_<PipelineOptions>(m, "Options")
      .def(py::init<>())
      .def_readwrite("mesh", &PipelineOptions::mesh)
      .def_readwrite("features", &PipelineOptions::features)
      .def_readwrite("field", &PipelineOptions::field)
      .def_readwrite("param", &PipelineOptions::param)
      .def_readwrite("align", &PipelineOptions::align)
      .def_readwrite("tmesh", &PipelineOptions::tmesh)
      .def_readwrite("optimize", &PipelineOptions::optimize)
      .def_readwrite("fit", &PipelineOptions::fit)
      .def_property(
          "until", [](const PipelineOptions& o) { return o.until ? stageName(*o.until) : std::string(); },
          [](PipelineOptions& o, const std::string& s) {
            if (s.empty()) o.until.reset();
            else o.until = parseStage(s);
          },
          "last stage to run: '' (all implemented), 'info', 'field', 'param', 'align', 'tmesh', 'optimize' or 'fit'")
      .def(
          "validate", [](const PipelineOptions& o) { validate(o); },
          "raises InvalidInputError naming the first option of any group out of its range (option_ranges())");
}

/// PyResult as Result: the stats, report and JSON, and arrays in the caller's indexing.
void bindResult(py::module_& m) {
  py::class_<PyResult>(m, "Result")
      .def_property_readonly("stats", &PyResult::stats, "dict of numbers under the documented keys")
      .def_property_readonly("warnings", [](const PyResult& r) { return r.result->warnings; })
      .def_property_readonly("report", [](const PyResult& r) { return formatReport(*r.result); })
      .def_property_readonly("stages", &PyResult::stages)
      .def("to_json", [](const PyResult& r) { return layoutJson(*r.result).dump(1); }, "the layout.json document")
      .def("write", [](const PyResult& r, const std::string& dir) { writeLayoutFiles(*r.result, dir); },
           py::arg("directory"), "writes DIR/layout.json and the files of the stages that ran")
      .def_property_readonly("feature_edges", &PyResult::featureEdges)
      .def_property_readonly("singular_vertices", &PyResult::singularVertices)
      .def_property_readonly("singular_indices", &PyResult::singularIndices)
      .def_property_readonly("corner_uv", &PyResult::cornerUv,
                             "(M*3, 2) global parametrization per triangle corner (param stage)")
      .def_property_readonly("triangle_patch", &PyResult::trianglePatch, "(M,) patch per triangle (tmesh stage)")
      .def_property_readonly("corner_patch_uv", &PyResult::cornerPatchUv,
                             "(M*3, 2) patch-local (s, t) per triangle corner (tmesh stage)")
      .def_property_readonly("patch_sizes", &PyResult::patchSizes, "(P, 2) parametric length, width per patch")
      .def_property_readonly("quad_vertices", &PyResult::quadVertices, "(QV, 3) fine quad mesh vertices")
      .def_property_readonly("quads", &PyResult::quadFaces, "(Q, 4) fine quad mesh faces")
      .def_property_readonly("quad_patch", &PyResult::quadPatch, "(Q,) patch of each fine quad (tmesh stage)")
      .def_property_readonly("quad_patch_st", &PyResult::quadPatchSt,
                             "(4Q, 2) patch-local (s, t) of each fine quad corner (row 4 q + c), as corner_patch_uv")
      .def_property_readonly("quad_triangle", &PyResult::quadTriangle,
                             "(Q,) triangle holding each fine quad's centre (indices as in triangle_patch)")
      .def_property_readonly("fit_control_points", &PyResult::fitControlPoints,
                             "(TV, 3) fitted control points, one per T-mesh vertex (fit stage)")
      .def_property_readonly("fit_faces", &PyResult::fitFaces,
                             "control polygons (lists of control point ids); fit_face_patch gives their patches")
      .def_property_readonly("fit_face_patch", &PyResult::fitFacePatch, "(C,) patch of each control polygon (fit stage)")
      .def_property_readonly("refined_vertices", &PyResult::refinedVertices,
                             "(RV, 3) vertices of the refined mesh the per-triangle arrays refer to (None: not refined)")
      .def_property_readonly("refined_triangles", &PyResult::refinedTriangles,
                             "(RF, 3) triangles of the refined mesh (None: the input was not refined)")
      .def_property_readonly("refined_triangle_origin", &PyResult::refinedTriangleOrigin,
                             "(RF,) input triangle that each refined triangle lies in (None: not refined)")
      .def_property_readonly("refined_vertex_origin", &PyResult::refinedVertexOrigin,
                             "(RV,) input vertex each refined vertex is (-1: a new one; None: not refined)")
      .def_property_readonly("fit_creases", &PyResult::fitCreases,
                             "(K, 2) control edges that are infinitely sharp creases (fit stage)");
}

/// run(vertices, triangles, options, feature_edges, progress) -> Result.
void bindRun(py::module_& m) {
  m.def(
      "run",
      [](py::object vertices, py::object triangles, std::optional<PipelineOptions> options, py::object featureEdges,
         std::optional<py::function> progress) {
        auto V = toMatrix<RowMatrixXd, double>(vertices, 3, "vertices");
        auto F = toMatrix<RowMatrixXi, int>(triangles, 3, "triangles");
        RowMatrixXi E(0, 2);
        if (!featureEdges.is_none()) E = toMatrix<RowMatrixXi, int>(featureEdges, 2, "feature_edges");
        PipelineOptions opts = options ? *options : PipelineOptions{};
        ProgressCallback cb = progressCallback(progress);
        PyResult out;
        {
          py::gil_scoped_release release;
          out.result = std::make_shared<LayoutResult>(runPipeline(V, F, opts, E, cb));
        }
        out.setInputSizes(int(V.rows()), int(F.rows()));
        return out;
      },
      py::arg("vertices"), py::arg("triangles"), py::arg("options") = py::none(),
      py::arg("feature_edges") = py::none(), py::arg("progress") = py::none(),
      "Runs the pipeline on float64 (N, 3) vertices and int32 (M, 3) triangles. The GIL is released during native "
      "work; progress(stage, fraction) may return False to cancel (raises CancelledError).");
}

/// rerun(result, options, from_stage, progress) -> Result.
void bindRerun(py::module_& m) {
  m.def(
      "rerun",
      [](const PyResult& previous, std::optional<PipelineOptions> options, const std::string& fromStage,
         std::optional<py::function> progress) {
        PipelineOptions opts = options ? *options : PipelineOptions{};
        const Stage from = parseStage(fromStage);
        ProgressCallback cb = progressCallback(progress);
        PyResult out;
        out.inputVertices = previous.inputVertices;
        out.inputTriangles = previous.inputTriangles;
        {
          py::gil_scoped_release release;
          out.result = std::make_shared<LayoutResult>(rerunPipeline(*previous.result, opts, from, cb));
        }
        return out;
      },
      py::arg("result"), py::arg("options") = py::none(), py::arg("from_stage") = "optimize",
      py::arg("progress") = py::none(),
      "Runs the stages from from_stage ('align', 'tmesh', 'optimize' or 'fit') again on an earlier Result with new "
      "options, reusing the mesh, field and parametrization (and the T-mesh for 'fit'). The GIL is released.");
}

} // namespace

PYBIND11_MODULE(_native, m) {
  m.doc() = "Feature-aligned T-mesh patch layouts (Myles et al. 2010): native pipeline";

  bindExceptions(m);
  bindOptionRanges(m);
  bindMeshOptions(m);
  bindFeatureOptions(m);
  bindCrossFieldOptions(m);
  bindParametrizationOptions(m);
  bindAlignmentOptions(m);
  bindTMeshOptions(m);
  bindOptimizationOptions(m);
  bindFitOptions(m);
  bindPipelineOptions(m);
  bindResult(m);
  bindRun(m);
  bindRerun(m);
}
