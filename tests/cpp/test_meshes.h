#pragma once
// Generated test meshes and helpers shared by the C++ tests.
#include "tmesh/mesh.h"

#include <gtest/gtest.h>
#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/topologyDescriptor.h>
#include <opensubdiv/far/topologyRefinerFactory.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

namespace tmesh::testing {

using MeshArrays = std::pair<RowMatrixXd, RowMatrixXi>;

/// Expects fn() to throw InvalidInput whose message contains `needle`.
inline void expectInvalid(const std::function<void()>& fn, const std::string& needle) {
  try {
    fn();
    ADD_FAILURE() << "expected InvalidInput containing '" << needle << "', nothing was thrown";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
        << "message '" << e.what() << "' does not contain '" << needle << "'";
  }
}

inline bool sharedMeshesAvailable() { return std::filesystem::is_directory(TMESH_SHARED_MESHES); }

inline std::string sharedMeshPath(const std::string& name) { return std::string(TMESH_SHARED_MESHES) + "/" + name; }

/// The vertices and triangles of a mesh of ../shared/meshes as the file has them, before any repair (the caller checks
/// that the file exists and skips otherwise).
inline MeshArrays readShared(const std::string& name) {
  RowMatrixXd V;
  std::vector<std::vector<int>> polys;
  readMeshFile(sharedMeshPath(name), V, polys);
  return {V, trianglesFromPolygons(polys, false)};
}

/// Loads a mesh of ../shared/meshes (the caller checks sharedMeshesAvailable() and skips otherwise).
inline Mesh loadShared(const std::string& name, const MeshOptions& options = {}) {
  const auto [V, F] = readShared(name);
  return buildMesh(V, F, options);
}

/// The shared meshes that the per-mesh suites instantiate: a fixed list, so those tests exist (and skip with a message)
/// when the folder is absent.
inline std::vector<std::string> sharedMeshParams() {
  return {"cube.obj",   "torus.obj",  "cylinder_open.obj", "sphere.obj", "fandisk.obj",
          "rockerarm.obj", "sculpt.obj", "holes3.obj",       "joint.obj",  "casting.obj"};
}

/// Test name of a sharedMeshParams() instance: the file name without its extension.
inline std::string sharedMeshTestName(const ::testing::TestParamInfo<std::string>& info) {
  return info.param.substr(0, info.param.find('.'));
}

/// The names of the shared meshes (all .obj files in the folder), sorted.
inline std::vector<std::string> sharedMeshNames() {
  std::vector<std::string> names;
  if (!sharedMeshesAvailable()) return names;
  for (const auto& entry : std::filesystem::directory_iterator(TMESH_SHARED_MESHES))
    if (entry.path().extension() == ".obj") names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

/// Axis-aligned unit cube centred at the origin, each side an n x n grid of squares split into two triangles.
inline MeshArrays cubeMesh(int n) {
  std::vector<Eigen::Vector3d> pts;
  std::map<std::tuple<long, long, long>, int> index;
  auto vertex = [&](const Eigen::Vector3d& p) {
    auto key = std::make_tuple(std::lround(p.x() * 2 * n), std::lround(p.y() * 2 * n), std::lround(p.z() * 2 * n));
    auto it = index.find(key);
    if (it != index.end()) return it->second;
    pts.push_back(p);
    return index[key] = int(pts.size()) - 1;
  };
  std::vector<Eigen::Vector3i> tris;
  for (int axis = 0; axis < 3; ++axis) {
    for (int sign = -1; sign <= 1; sign += 2) {
      Eigen::Vector3d normal = Eigen::Vector3d::Zero();
      normal[axis] = sign;
      Eigen::Vector3d u = Eigen::Vector3d::Zero(), v;
      u[(axis + 1) % 3] = 1;
      v = normal.cross(u);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          auto at = [&](int a, int b) {
            return vertex(0.5 * normal + (a / double(n) - 0.5) * u + (b / double(n) - 0.5) * v);
          };
          int a = at(i, j), b = at(i + 1, j), c = at(i + 1, j + 1), d = at(i, j + 1);
          tris.emplace_back(a, b, c);
          tris.emplace_back(a, c, d);
        }
    }
  }
  RowMatrixXd V(pts.size(), 3);
  for (size_t i = 0; i < pts.size(); ++i) V.row(i) = pts[i].transpose();
  RowMatrixXi F(tris.size(), 3);
  for (size_t i = 0; i < tris.size(); ++i) F.row(i) = tris[i].transpose();
  return {V, F};
}

/// Torus around z (major radius R, minor radius r), nu x nv quads split into triangles.
inline MeshArrays torusMesh(int nu, int nv, double R = 1.0, double r = 0.4) {
  RowMatrixXd V(nu * nv, 3);
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      double p = 2 * M_PI * i / nu, t = 2 * M_PI * j / nv;
      V.row(i * nv + j) << (R + r * std::cos(t)) * std::cos(p), (R + r * std::cos(t)) * std::sin(p), r * std::sin(t);
    }
  RowMatrixXi F(2 * nu * nv, 3);
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      int a = i * nv + j, b = ((i + 1) % nu) * nv + j, c = ((i + 1) % nu) * nv + (j + 1) % nv,
          d = i * nv + (j + 1) % nv;
      F.row(2 * (i * nv + j)) << a, b, c;
      F.row(2 * (i * nv + j) + 1) << a, c, d;
    }
  return {V, F};
}

/// `levels` 1-to-4 midpoint subdivisions of a triangle mesh (the new vertices at edge midpoints: the surface and its
/// creases stay exactly as they were, only the tessellation gets finer).
inline MeshArrays subdivideMidpoint(const RowMatrixXd& V0, RowMatrixXi F, int levels) {
  std::vector<Eigen::RowVector3d> pts;
  for (int i = 0; i < V0.rows(); ++i) pts.push_back(V0.row(i));
  for (int level = 0; level < levels; ++level) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      pts.push_back(0.5 * (pts[a] + pts[b]));
      return mid[key] = int(pts.size()) - 1;
    };
    RowMatrixXi next(4 * F.rows(), 3);
    for (int f = 0; f < F.rows(); ++f) {
      const int x = F(f, 0), y = F(f, 1), z = F(f, 2);
      const int a = midpoint(x, y), b = midpoint(y, z), c = midpoint(z, x);
      next.row(4 * f) << x, a, c;
      next.row(4 * f + 1) << y, b, a;
      next.row(4 * f + 2) << z, c, b;
      next.row(4 * f + 3) << a, b, c;
    }
    F = std::move(next);
  }
  RowMatrixXd V(pts.size(), 3);
  for (size_t i = 0; i < pts.size(); ++i) V.row(i) = pts[i];
  return {V, F};
}

/// Blender's cone (Add > Mesh > Cone: `segments` base vertices on the unit circle at z = -1, the apex at z = 1, the
/// base an n-gon) under a Subdivision Surface modifier of `levels` (Catmull-Clark by OpenSubdiv, vertices on the
/// limit surface as Blender puts them), each quad split along its first diagonal as Blender's loop triangles are.
inline MeshArrays subdividedCone(int segments, int levels) {
  namespace Far = OpenSubdiv::Far;
  std::vector<double> points;
  for (int i = 0; i < segments; ++i) {
    const double a = 2 * M_PI * i / segments;
    points.insert(points.end(), {-std::sin(a), std::cos(a), -1.0}); // Blender starts at +y, turning to -x
  }
  points.insert(points.end(), {0.0, 0.0, 1.0});
  std::vector<int> sizes, indices;
  for (int i = 0; i < segments; ++i) {
    sizes.push_back(3);
    indices.insert(indices.end(), {i, (i + 1) % segments, segments});
  }
  sizes.push_back(segments);
  for (int i = segments - 1; i >= 0; --i) indices.push_back(i); // the base, facing down
  Far::TopologyDescriptor desc;
  desc.numVertices = segments + 1;
  desc.numFaces = int(sizes.size());
  desc.numVertsPerFace = sizes.data();
  desc.vertIndicesPerFace = indices.data();
  using Factory = Far::TopologyRefinerFactory<Far::TopologyDescriptor>;
  std::unique_ptr<Far::TopologyRefiner> refiner(
      Factory::Create(desc, Factory::Options(OpenSubdiv::Sdc::SCHEME_CATMARK, OpenSubdiv::Sdc::Options())));
  Far::TopologyRefiner::UniformOptions uniform(levels);
  uniform.fullTopologyInLastLevel = true; // the limit needs the last level's edges too
  refiner->RefineUniform(uniform);
  struct Point {
    double x[3] = {0, 0, 0};
    void Clear() { x[0] = x[1] = x[2] = 0; }
    void AddWithWeight(const Point& p, double w) {
      for (int k = 0; k < 3; ++k) x[k] += w * p.x[k];
    }
  };
  std::vector<Point> level(points.size() / 3);
  for (size_t i = 0; i < level.size(); ++i)
    for (int k = 0; k < 3; ++k) level[i].x[k] = points[3 * i + size_t(k)];
  Far::PrimvarRefinerReal<double> primvar(*refiner);
  for (int l = 1; l <= levels; ++l) {
    std::vector<Point> next(size_t(refiner->GetLevel(l).GetNumVertices()));
    Point* dst = next.data();
    primvar.Interpolate(l, level.data(), dst);
    level = std::move(next);
  }
  std::vector<Point> limit(level.size());
  Point* dst = limit.data();
  primvar.Limit(level.data(), dst);
  const Far::TopologyLevel& last = refiner->GetLevel(levels);
  RowMatrixXd V(Eigen::Index(limit.size()), 3);
  for (size_t i = 0; i < limit.size(); ++i) V.row(Eigen::Index(i)) << limit[i].x[0], limit[i].x[1], limit[i].x[2];
  RowMatrixXi F(2 * last.GetNumFaces(), 3);
  for (int f = 0; f < last.GetNumFaces(); ++f) {
    const Far::ConstIndexArray q = last.GetFaceVertices(f);
    F.row(2 * f) << q[0], q[1], q[2];
    F.row(2 * f + 1) << q[0], q[2], q[3];
  }
  return {V, F};
}

/// Icosphere: icosahedron with `levels` 1-to-4 splits, projected to the unit sphere after each.
inline MeshArrays icosphere(int levels) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  RowMatrixXd V(12, 3);
  V << -1, t, 0, 1, t, 0, -1, -t, 0, 1, -t, 0, 0, -1, t, 0, 1, t, 0, -1, -t, 0, 1, -t, t, 0, -1, t, 0, 1, -t, 0, -1,
      -t, 0, 1;
  RowMatrixXi F(20, 3);
  F << 0, 11, 5, 0, 5, 1, 0, 1, 7, 0, 7, 10, 0, 10, 11, 1, 5, 9, 5, 11, 4, 11, 10, 2, 10, 7, 6, 7, 1, 8, 3, 9, 4, 3, 4,
      2, 3, 2, 6, 3, 6, 8, 3, 8, 9, 4, 9, 5, 2, 4, 11, 6, 2, 10, 8, 6, 7, 9, 8, 1;
  V.rowwise().normalize();
  for (int l = 0; l < levels; ++l) {
    const Eigen::Index before = V.rows();
    std::tie(V, F) = subdivideMidpoint(V, F, 1);
    V.bottomRows(V.rows() - before).rowwise().normalize(); // the new midpoints onto the sphere
  }
  return {V, F};
}

/// Moebius strip with n segments (a non-orientable surface: no consistent triangle orientation exists).
inline MeshArrays moebiusStrip(int n) {
  RowMatrixXd V(2 * n, 3);
  for (int i = 0; i < n; ++i) {
    double p = 2 * M_PI * i / n;
    for (int s = 0; s < 2; ++s) {
      double w = s ? 0.3 : -0.3;
      V.row(2 * i + s) << (1 + w * std::cos(p / 2)) * std::cos(p), (1 + w * std::cos(p / 2)) * std::sin(p),
          w * std::sin(p / 2);
    }
  }
  RowMatrixXi F(2 * n, 3);
  for (int i = 0; i < n; ++i) {
    int a = 2 * i, b = 2 * i + 1, c, d;
    if (i + 1 < n) c = 2 * (i + 1), d = 2 * (i + 1) + 1;
    else c = 1, d = 0; // the half twist
    F.row(2 * i) << a, c, b;
    F.row(2 * i + 1) << b, c, d;
  }
  return {V, F};
}

/// Closed surface of a union of unit voxels (cells (i, j, k) with 0 <= i < nx, 0 <= j < ny, 0 <= k < nz for which
/// `filled` is true): every face between a filled and an empty cell, as two triangles, outward-oriented, vertices
/// merged on the integer lattice. The caller avoids voxels touching only along an edge or at a corner (non-manifold).
inline MeshArrays voxelSurface(int nx, int ny, int nz, const std::function<bool(int, int, int)>& filled) {
  auto in = [&](int i, int j, int k) {
    return i >= 0 && j >= 0 && k >= 0 && i < nx && j < ny && k < nz && filled(i, j, k);
  };
  std::map<std::tuple<int, int, int>, int> index;
  std::vector<Eigen::Vector3d> pts;
  auto vertex = [&](int x, int y, int z) {
    auto key = std::make_tuple(x, y, z);
    auto it = index.find(key);
    if (it != index.end()) return it->second;
    pts.emplace_back(x, y, z);
    return index[key] = int(pts.size()) - 1;
  };
  std::vector<Eigen::Vector3i> tris;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k) {
        if (!in(i, j, k)) continue;
        for (int axis = 0; axis < 3; ++axis)
          for (int sign = 0; sign < 2; ++sign) {
            int c[3] = {i, j, k};
            c[axis] += sign ? 1 : -1;
            if (in(c[0], c[1], c[2])) continue;
            // the face's four corners, counter-clockwise seen from outside (normal = +/- axis)
            int u = (axis + 1) % 3, v = (axis + 2) % 3;
            int base[3] = {i, j, k};
            base[axis] += sign;
            auto corner = [&](int du, int dv) {
              int p[3] = {base[0], base[1], base[2]};
              p[u] += du;
              p[v] += dv;
              return vertex(p[0], p[1], p[2]);
            };
            int a = corner(0, 0), b = corner(1, 0), cc = corner(1, 1), d = corner(0, 1);
            if (sign) {
              tris.emplace_back(a, b, cc);
              tris.emplace_back(a, cc, d);
            } else {
              tris.emplace_back(a, cc, b);
              tris.emplace_back(a, d, cc);
            }
          }
      }
  RowMatrixXd V(pts.size(), 3);
  for (size_t i = 0; i < pts.size(); ++i) V.row(i) = pts[i].transpose();
  RowMatrixXi F(tris.size(), 3);
  for (size_t i = 0; i < tris.size(); ++i) F.row(i) = tris[i].transpose();
  return {V, F};
}

/// Closed genus-`holes` surface: a slab (2 * holes + 1) x 3 x 1 voxels with a square hole through every other
/// column of the middle row.
inline MeshArrays holedSlab(int holes) {
  return voxelSurface(2 * holes + 1, 3, 1, [](int i, int j, int) { return !(j == 1 && i % 2 == 1); });
}

/// Planar grid of nx x ny unit squares split into triangles (z = 0), one boundary loop with four corners.
inline MeshArrays gridPlate(int nx, int ny) {
  RowMatrixXd V((nx + 1) * (ny + 1), 3);
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) V.row(j * (nx + 1) + i) << i, j, 0;
  RowMatrixXi F(2 * nx * ny, 3);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      int a = j * (nx + 1) + i, b = a + 1, c = a + nx + 2, d = a + nx + 1;
      F.row(2 * (j * nx + i)) << a, b, c;
      F.row(2 * (j * nx + i) + 1) << a, c, d;
    }
  return {V, F};
}

} // namespace tmesh::testing
