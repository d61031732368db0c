#pragma once
/// Fuzzing harnesses shared by the libFuzzer targets (native/fuzz/fuzz_*.cpp) and the regression test that replays
/// tests/fuzz_corpus (tests/cpp/test_robustness.cpp), so both run exactly the same code on an input.
///
/// Contract checked on every input: the library either succeeds or throws InvalidInput. Any other exception (an
/// AlgorithmFailure on accepted input, an Eigen assertion, std::bad_alloc, ...) is a finding and propagates to the
/// caller; so does a broken invariant of the result (FuzzFinding). Crashes and sanitizer reports are findings too.

#include "tmesh/errors.h"
#include "tmesh/mesh.h"
#include "tmesh/pipeline.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace tmesh::fuzz {

/// A broken invariant on an input the library accepted.
class FuzzFinding : public std::logic_error {
public:
  using std::logic_error::logic_error;
};

/// Reads the fuzzer's bytes as a stream; past the end every read returns 0, so any byte string decodes.
class ByteReader {
public:
  ByteReader(const uint8_t* data, size_t size) : data_(data), size_(size) {}
  bool empty() const { return pos_ >= size_; }
  uint8_t byte() { return pos_ < size_ ? data_[pos_++] : 0; }
  int8_t signedByte() { return int8_t(byte()); }
  uint16_t word() { return uint16_t(byte() | (byte() << 8)); }

private:
  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
};

// ---------------------------------------------------------------------------------------------------------------
// (a) File readers
// ---------------------------------------------------------------------------------------------------------------

/// Extension chosen by the first byte: its low two bits pick the format; bit 2 asks trianglesFromPolygons to
/// fan-triangulate; bit 3 selects RepairPolicy::Reject.
inline const char* readerExtension(uint8_t first) {
  static const char* kExt[] = {".obj", ".off", ".ply", ".stl"};
  return kExt[first & 3];
}

/// Writes bytes[1..] to a private temporary file with the extension chosen by bytes[0], then reads, converts and
/// validates it. Returns true if the mesh was accepted, false on InvalidInput; throws on anything else.
inline bool runReaderInput(const uint8_t* data, size_t size) {
  if (size == 0) return false;
  const uint8_t first = data[0];
  namespace fs = std::filesystem;
  const fs::path path = fs::temp_directory_path() /
                        ("tmesh_fuzz_" + std::to_string(::getpid()) + readerExtension(first));
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data + 1), std::streamsize(size - 1));
  }
  struct Remove {
    fs::path p;
    ~Remove() {
      std::error_code ec;
      fs::remove(p, ec);
    }
  } remover{path};
  try {
    RowMatrixXd V;
    std::vector<std::vector<int>> polygons;
    readMeshFile(path.string(), V, polygons);
    RowMatrixXi F = trianglesFromPolygons(polygons, (first & 4) != 0);
    MeshOptions options;
    if (first & 8) options.repair = RepairPolicy::Reject;
    Mesh mesh = buildMesh(V, F, options);
    if (mesh.stats.vertices != mesh.numVertices() || mesh.stats.triangles != mesh.numFaces())
      throw FuzzFinding("mesh statistics disagree with the arrays");
    if (mesh.stats.eulerCharacteristic != mesh.stats.vertices - mesh.stats.edges + mesh.stats.triangles)
      throw FuzzFinding("Euler characteristic disagrees with V - E + F");
    return true;
  } catch (const InvalidInput&) {
    return false;
  }
}

// ---------------------------------------------------------------------------------------------------------------
// (b) Pipeline on small meshes decoded from bytes
// ---------------------------------------------------------------------------------------------------------------

struct FuzzMesh {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3i> faces;
  std::vector<std::pair<int, int>> userEdges;
};

/// Planar n x m grid of squares split into triangles (one boundary loop, 4 corners).
inline FuzzMesh gridPlate(int n, int m) {
  FuzzMesh g;
  for (int j = 0; j <= m; ++j)
    for (int i = 0; i <= n; ++i) g.points.emplace_back(double(i), double(j), 0.0);
  auto id = [&](int i, int j) { return j * (n + 1) + i; };
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < n; ++i) {
      g.faces.emplace_back(id(i, j), id(i + 1, j), id(i + 1, j + 1));
      g.faces.emplace_back(id(i, j), id(i + 1, j + 1), id(i, j + 1));
    }
  return g;
}

/// Torus with nu x nv quads split into triangles.
inline FuzzMesh smallTorus(int nu, int nv) {
  FuzzMesh t;
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      double p = 2 * M_PI * i / nu, q = 2 * M_PI * j / nv;
      t.points.emplace_back((1 + 0.4 * std::cos(q)) * std::cos(p), (1 + 0.4 * std::cos(q)) * std::sin(p),
                            0.4 * std::sin(q));
    }
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      int a = i * nv + j, b = ((i + 1) % nu) * nv + j, c = ((i + 1) % nu) * nv + (j + 1) % nv,
          d = i * nv + (j + 1) % nv;
      t.faces.emplace_back(a, b, c);
      t.faces.emplace_back(a, c, d);
    }
  return t;
}

/// Octahedron, each face split into four (a coarse sphere).
inline FuzzMesh smallSphere() {
  FuzzMesh s;
  s.points = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  std::vector<Eigen::Vector3i> base = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                                       {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  std::map<std::pair<int, int>, int> mid;
  auto midpoint = [&](int a, int b) {
    auto key = std::minmax(a, b);
    auto it = mid.find(key);
    if (it != mid.end()) return it->second;
    s.points.push_back((s.points[a] + s.points[b]).normalized());
    return mid[key] = int(s.points.size()) - 1;
  };
  for (const auto& f : base) {
    int a = midpoint(f[0], f[1]), b = midpoint(f[1], f[2]), c = midpoint(f[2], f[0]);
    s.faces.emplace_back(f[0], a, c);
    s.faces.emplace_back(f[1], b, a);
    s.faces.emplace_back(f[2], c, b);
    s.faces.emplace_back(a, b, c);
  }
  return s;
}

/// Axis-aligned box made of 12 triangles (sharp edges everywhere).
inline FuzzMesh smallBox() {
  FuzzMesh b;
  for (int i = 0; i < 8; ++i) b.points.emplace_back(i & 1, (i >> 1) & 1, (i >> 2) & 1);
  b.faces = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
             {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
  return b;
}

/// Flips the edge opposite corner k of face f if the result is a valid triangulation; returns whether it did.
inline bool flipEdge(FuzzMesh& m, int f, int k) {
  const int a = m.faces[f][(k + 1) % 3], b = m.faces[f][(k + 2) % 3], c = m.faces[f][k];
  // face f = (c, a, b) traverses a -> b; its neighbour traverses b -> a
  int g = -1, d = -1;
  for (int h = 0; h < int(m.faces.size()) && g < 0; ++h)
    for (int j = 0; j < 3; ++j)
      if (h != f && m.faces[h][j] == b && m.faces[h][(j + 1) % 3] == a) g = h, d = m.faces[h][(j + 2) % 3];
  if (g < 0 || d == c) return false;
  for (const auto& face : m.faces)
    for (int j = 0; j < 3; ++j)
      if ((face[j] == c && face[(j + 1) % 3] == d) || (face[j] == d && face[(j + 1) % 3] == c)) return false;
  m.faces[f] = Eigen::Vector3i(c, a, d);
  m.faces[g] = Eigen::Vector3i(d, b, c);
  return true;
}

/// Decodes a mesh and pipeline options from the bytes.
///  byte 0: mode. mode % 6 == 0: raw soup (vertex count, quantized coordinates, triangles as index triples);
///          otherwise a base mesh (plate, torus, sphere, box, two boxes) edited by operations:
///          move a vertex, snap a vertex onto another or onto an edge midpoint, flip an edge, delete a triangle,
///          mark a user feature edge, rescale everything by a power of ten, change an option.
inline FuzzMesh decodeMesh(ByteReader& in, PipelineOptions& options) {
  const uint8_t mode = in.byte();
  FuzzMesh m;
  if (mode % 6 == 0) {
    const int nv = 3 + in.byte() % 40;
    for (int i = 0; i < nv; ++i) {
      double x = in.signedByte(), y = in.signedByte(), z = in.signedByte();
      m.points.emplace_back(x / 16.0, y / 16.0, z / 16.0);
    }
    const int nf = 1 + in.byte() % 80;
    for (int f = 0; f < nf; ++f) {
      int a = in.byte() % nv, b = in.byte() % nv, c = in.byte() % nv;
      m.faces.emplace_back(a, b, c);
    }
    return m;
  }
  switch (mode % 6) {
  case 1: m = gridPlate(1 + in.byte() % 5, 1 + in.byte() % 5); break;
  case 2: m = smallTorus(3 + in.byte() % 6, 3 + in.byte() % 5); break;
  case 3: m = smallSphere(); break;
  case 4: m = smallBox(); break;
  default: {
    m = smallBox();
    FuzzMesh other = smallBox();
    const int off = int(m.points.size());
    for (auto p : other.points) m.points.push_back(p + Eigen::Vector3d(3, 0, 0));
    for (auto f : other.faces) m.faces.push_back(f + Eigen::Vector3i::Constant(off));
  }
  }
  for (int op = 0; op < 64 && !in.empty(); ++op) {
    const int nv = int(m.points.size()), nf = int(m.faces.size());
    if (nf == 0) break;
    switch (in.byte() % 9) {
    case 0: { // move a vertex by up to ~2 edge lengths
      int v = in.word() % nv;
      double dx = in.signedByte(), dy = in.signedByte(), dz = in.signedByte();
      m.points[v] += Eigen::Vector3d(dx, dy, dz) / 64.0;
      break;
    }
    case 1: { // put a vertex exactly on another (a duplicate position) or on the midpoint of a face's edge
      int v = in.word() % nv, f = in.word() % nf, k = in.byte() % 3;
      const Eigen::Vector3d p = m.points[m.faces[f][k]], q = m.points[m.faces[f][(k + 1) % 3]];
      m.points[v] = (in.byte() & 1) ? p : Eigen::Vector3d(0.5 * (p + q));
      break;
    }
    case 2: flipEdge(m, in.word() % nf, in.byte() % 3); break;
    case 3: m.faces.erase(m.faces.begin() + in.word() % nf); break;
    case 4: { // a user feature edge: a mesh edge, or (rarely) any vertex pair
      int f = in.word() % nf, k = in.byte() % 3;
      if (k == 2 && (in.byte() & 7) == 0) m.userEdges.emplace_back(in.word() % nv, in.word() % nv);
      else m.userEdges.emplace_back(m.faces[f][k], m.faces[f][(k + 1) % 3]);
      break;
    }
    case 5: { // uniform scale by 10^e, e in [-12, 30]
      const int e = int(in.byte() % 43) - 12;
      for (auto& p : m.points) p *= std::pow(10.0, e);
      break;
    }
    case 6: { // options, including out-of-range values (must be InvalidInput)
      switch (in.byte() % 5) {
      case 0: options.features.sharpAngleDegrees = double(in.byte()); break;
      case 1: options.features.ridgeThreshold = in.signedByte() / 16.0; break;
      case 2: options.field.salientWeight = in.signedByte() / 8.0; break;
      case 3: options.field.hardFeatureAlignment = in.byte() & 1; break;
      default: options.mesh.repair = (in.byte() & 1) ? RepairPolicy::Reject : RepairPolicy::Repair;
      }
      break;
    }
    case 7: { // add a vertex in the middle of a face (1 to 3 split), possibly pushed off the plane
      int f = in.word() % nf;
      Eigen::Vector3i t = m.faces[f];
      Eigen::Vector3d c = (m.points[t[0]] + m.points[t[1]] + m.points[t[2]]) / 3.0;
      Eigen::Vector3d n = (m.points[t[1]] - m.points[t[0]]).cross(m.points[t[2]] - m.points[t[0]]);
      c += n * (in.signedByte() / 256.0);
      m.points.push_back(c);
      const int w = nv;
      m.faces[f] = Eigen::Vector3i(t[0], t[1], w);
      m.faces.emplace_back(t[1], t[2], w);
      m.faces.emplace_back(t[2], t[0], w);
      break;
    }
    default: { // reverse one triangle (inconsistent orientation unless it is isolated)
      int f = in.word() % nf;
      std::swap(m.faces[f][1], m.faces[f][2]);
    }
    }
  }
  return m;
}

/// Decodes a mesh from the bytes and runs runPipeline(until field). Returns true if the input was accepted, false on
/// InvalidInput; throws FuzzFinding if an accepted result breaks an invariant (index sum == chi, counts), and
/// propagates any other exception.
inline bool runPipelineInput(const uint8_t* data, size_t size) {
  ByteReader in(data, size);
  PipelineOptions options;
  options.until = Stage::Field;
  FuzzMesh m = decodeMesh(in, options);
  RowMatrixXd V(int(m.points.size()), 3);
  for (size_t i = 0; i < m.points.size(); ++i) V.row(i) = m.points[i].transpose();
  RowMatrixXi F(int(m.faces.size()), 3);
  for (size_t i = 0; i < m.faces.size(); ++i) F.row(i) = m.faces[i].transpose();
  RowMatrixXi E(int(m.userEdges.size()), 2);
  for (size_t i = 0; i < m.userEdges.size(); ++i) E.row(i) << m.userEdges[i].first, m.userEdges[i].second;
  try {
    LayoutResult r = runPipeline(V, F, options, E);
    if (!r.field) throw FuzzFinding("the field stage did not run");
    const int chi = r.mesh.stats.eulerCharacteristic;
    if (std::abs(r.field->indexSum - chi) > 1e-9)
      throw FuzzFinding("index sum " + std::to_string(r.field->indexSum) + " != Euler characteristic " +
                        std::to_string(chi));
    int quarters = 0;
    for (const auto& s : r.field->singularities) {
      if (s.vertex < 0 || s.vertex >= r.mesh.numVertices()) throw FuzzFinding("singularity at an invalid vertex");
      quarters += s.quarterIndex;
    }
    if (quarters != 4 * chi)
      throw FuzzFinding("singularity quarter indices sum to " + std::to_string(quarters) + ", not 4 chi = " +
                        std::to_string(4 * chi));
    if (r.field->faceDir.rows() != r.mesh.numFaces() || !r.field->faceDir.allFinite())
      throw FuzzFinding("face directions missing or not finite");
    return true;
  } catch (const InvalidInput&) {
    return false;
  }
}

} // namespace tmesh::fuzz
