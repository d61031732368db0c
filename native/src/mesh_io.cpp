// Mesh files: OBJ, OFF and PLY parsed here (strictly, every count checked), STL through OpenMesh's reader after a
// check of what that reader cannot survive; polygons are kept as they are in the file.
#include "tmesh/errors.h"
#include "tmesh/mesh.h"

#include <OpenMesh/Core/IO/IOManager.hh>
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/IO/importer/BaseImporter.hh>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace tmesh {
namespace {

/// Collects the raw polygon soup from OpenMesh's readers without building topology, so that non-manifold input is
/// reported by our validation instead of being silently dropped by OpenMesh's add_face.
class SoupImporter : public OpenMesh::IO::BaseImporter {
public:
  using VertexHandle = OpenMesh::VertexHandle;
  using HalfedgeHandle = OpenMesh::HalfedgeHandle;
  using EdgeHandle = OpenMesh::EdgeHandle;
  using FaceHandle = OpenMesh::FaceHandle;
  std::vector<Eigen::Vector3d> points;
  std::vector<std::vector<int>> faces;

  VertexHandle add_vertex(const OpenMesh::Vec3f& p) override { return add_vertex(OpenMesh::Vec3d(p)); }
  VertexHandle add_vertex(const OpenMesh::Vec3d& p) override {
    points.emplace_back(p[0], p[1], p[2]);
    return VertexHandle(int(points.size()) - 1);
  }
  VertexHandle add_vertex() override { return add_vertex(OpenMesh::Vec3d(0, 0, 0)); }
  HalfedgeHandle add_edge(VertexHandle, VertexHandle) override { return HalfedgeHandle(); }
  FaceHandle add_face(const VHandles& idx) override {
    std::vector<int> f;
    f.reserve(idx.size());
    for (auto v : idx) f.push_back(v.idx());
    faces.push_back(std::move(f));
    return FaceHandle(int(faces.size()) - 1);
  }
  FaceHandle add_face(HalfedgeHandle) override { return FaceHandle(); }
  void add_face_texcoords(FaceHandle, VertexHandle, const std::vector<OpenMesh::Vec2f>&) override {}
  void add_face_texcoords(FaceHandle, VertexHandle, const std::vector<OpenMesh::Vec3f>&) override {}
  void set_face_texindex(FaceHandle, int) override {}
  void set_point(VertexHandle v, const OpenMesh::Vec3f& p) override {
    if (v.idx() >= 0 && v.idx() < int(points.size())) points[v.idx()] = Eigen::Vector3d(p[0], p[1], p[2]);
  }
  void set_halfedge(VertexHandle, HalfedgeHandle) override {}
  void set_normal(VertexHandle, const OpenMesh::Vec3f&) override {}
  void set_normal(VertexHandle, const OpenMesh::Vec3d&) override {}
  void set_color(VertexHandle, const OpenMesh::Vec3uc&) override {}
  void set_color(VertexHandle, const OpenMesh::Vec4uc&) override {}
  void set_color(VertexHandle, const OpenMesh::Vec3f&) override {}
  void set_color(VertexHandle, const OpenMesh::Vec4f&) override {}
  void set_texcoord(VertexHandle, const OpenMesh::Vec2f&) override {}
  void set_status(VertexHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_next(HalfedgeHandle, HalfedgeHandle) override {}
  void set_face(HalfedgeHandle, FaceHandle) override {}
  void request_face_texcoords2D() override {}
  void set_texcoord(HalfedgeHandle, const OpenMesh::Vec2f&) override {}
  void set_texcoord(VertexHandle, const OpenMesh::Vec3f&) override {}
  void set_texcoord(HalfedgeHandle, const OpenMesh::Vec3f&) override {}
  void set_status(HalfedgeHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_color(EdgeHandle, const OpenMesh::Vec3uc&) override {}
  void set_color(EdgeHandle, const OpenMesh::Vec4uc&) override {}
  void set_color(EdgeHandle, const OpenMesh::Vec3f&) override {}
  void set_color(EdgeHandle, const OpenMesh::Vec4f&) override {}
  void set_status(EdgeHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_normal(FaceHandle, const OpenMesh::Vec3f&) override {}
  void set_normal(FaceHandle, const OpenMesh::Vec3d&) override {}
  void set_color(FaceHandle, const OpenMesh::Vec3uc&) override {}
  void set_color(FaceHandle, const OpenMesh::Vec4uc&) override {}
  void set_color(FaceHandle, const OpenMesh::Vec3f&) override {}
  void set_color(FaceHandle, const OpenMesh::Vec4f&) override {}
  void set_status(FaceHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void add_texture_information(int, std::string) override {}
  size_t n_vertices() const override { return points.size(); }
  size_t n_faces() const override { return faces.size(); }
  size_t n_edges() const override { return 0; }
};

/// Strict ASCII OFF reader: OpenMesh's OFF reader leaves indices uninitialized on truncated files, so OFF is parsed
/// here with every count checked.
void readOff(const std::string& path, std::vector<Eigen::Vector3d>& points, std::vector<std::vector<int>>& faces) {
  std::ifstream in(path);
  TMESH_REQUIRE(in, "cannot read '" << path << "': cannot open the file");
  std::string header;
  in >> header;
  TMESH_REQUIRE(header == "OFF" || header == "NOFF" || header == "COFF" || header == "CNOFF",
                "cannot read '" << path << "': not an ASCII OFF file (header '" << header.substr(0, 16) << "')");
  // Skip comments between the header and the counts.
  auto skipComments = [&] {
    in >> std::ws;
    while (in.peek() == '#') {
      std::string line;
      std::getline(in, line);
      in >> std::ws;
    }
  };
  skipComments();
  long nv = -1, nf = -1, ne = -1;
  in >> nv >> nf >> ne;
  TMESH_REQUIRE(in && nv >= 0 && nf >= 0, "cannot read '" << path << "': malformed counts line");
  TMESH_REQUIRE(nv < (1L << 31) && nf < (1L << 31), "cannot read '" << path << "': counts are too large");
  const bool normals = header.find('N') != std::string::npos, colors = header[0] == 'C';
  // The counts are not trusted for allocation: a few bytes can claim 2^31 vertices. Grow as lines are read.
  points.assign(size_t(std::min(nv, 1L << 16)), Eigen::Vector3d::Zero());
  for (long i = 0; i < nv; ++i) {
    skipComments();
    std::string line;
    std::getline(in, line);
    std::istringstream ls(line);
    double x, y, z;
    ls >> x >> y >> z;
    TMESH_REQUIRE(!ls.fail(), "cannot read '" << path << "': vertex " << i << " of " << nv
                                              << " is missing or malformed (truncated file?)");
    if (i >= long(points.size())) points.resize(std::min<size_t>(size_t(nv), 2 * points.size() + 1));
    points[i] = Eigen::Vector3d(x, y, z);
    (void)normals, (void)colors;
  }
  faces.assign(size_t(std::min(nf, 1L << 16)), {});
  for (long f = 0; f < nf; ++f) {
    skipComments();
    std::string line;
    std::getline(in, line);
    std::istringstream ls(line);
    long n = -1;
    ls >> n;
    TMESH_REQUIRE(!ls.fail() && n >= 0 && n < 1000000,
                  "cannot read '" << path << "': face " << f << " of " << nf << " is missing or malformed (truncated file?)");
    if (f >= long(faces.size())) faces.resize(std::min<size_t>(size_t(nf), 2 * faces.size() + 1));
    faces[f].assign(size_t(std::min(n, 64L)), 0);
    for (long k = 0; k < n; ++k) {
      long v = -1;
      ls >> v;
      TMESH_REQUIRE(!ls.fail(), "cannot read '" << path << "': face " << f << " has fewer than " << n << " indices");
      TMESH_REQUIRE(v >= 0 && v < nv, "cannot read '" << path << "': face " << f << " references vertex " << v
                                                      << ", but the file has " << nv << " vertices");
      if (k >= long(faces[f].size())) faces[f].resize(size_t(k) + 1);
      faces[f][k] = int(v);
    }
  }
}

/// Strict OBJ reader (v and f lines; everything else is ignored). OpenMesh's OBJ reader silently skips a vertex line
/// it cannot parse ("v 0 nan 0", "v 1 0"), which shifts the index of every later vertex, and drops faces with
/// malformed indices; here both are errors naming the line, and non-finite coordinates reach buildMesh's check.
void readObj(const std::string& path, std::vector<Eigen::Vector3d>& points, std::vector<std::vector<int>>& faces) {
  std::ifstream in(path, std::ios::binary);
  TMESH_REQUIRE(in, "cannot read '" << path << "': cannot open the file");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  size_t pos = 0;
  long lineNo = 0;
  std::string line;
  auto isSpace = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; };
  while (pos < text.size()) {
    // one logical line (a trailing backslash continues it)
    line.clear();
    const long firstLine = lineNo + 1;
    for (;;) {
      size_t end = text.find('\n', pos);
      if (end == std::string::npos) end = text.size();
      ++lineNo;
      size_t stop = end;
      while (stop > pos && isSpace(text[stop - 1])) --stop;
      bool continued = stop > pos && text[stop - 1] == '\\';
      line.append(text, pos, continued ? stop - 1 - pos : stop - pos);
      pos = end + 1;
      if (!continued || pos >= text.size()) break;
      line.push_back(' ');
    }
    TMESH_REQUIRE(line.find('\0') == std::string::npos,
                  "cannot read '" << path << "': line " << firstLine << " contains a NUL byte (not a text OBJ file)");
    size_t i = 0;
    while (i < line.size() && isSpace(line[i])) ++i;
    if (i + 1 >= line.size() || !isSpace(line[i + 1]) || (line[i] != 'v' && line[i] != 'f')) continue;
    const char kind = line[i];
    const char* p = line.c_str() + i + 1;
    if (kind == 'v') {
      double xyz[3];
      for (double& x : xyz) {
        while (isSpace(*p)) ++p;
        char* end = nullptr;
        x = std::strtod(p, &end); // accepts nan / inf; out-of-range values become +-inf (rejected by buildMesh)
        TMESH_REQUIRE(end != p && (*end == 0 || isSpace(*end)),
                      "cannot read '" << path << "': line " << firstLine << ": vertex " << points.size()
                                      << " needs three numeric coordinates, got '" << line.substr(i, 60) << "'");
        p = end;
      }
      points.emplace_back(xyz[0], xyz[1], xyz[2]);
    } else {
      std::vector<int> face;
      for (;;) {
        while (isSpace(*p)) ++p;
        if (*p == 0) break;
        char* end = nullptr;
        errno = 0;
        long v = std::strtol(p, &end, 10);
        TMESH_REQUIRE(end != p && errno == 0 && (*end == 0 || *end == '/' || isSpace(*end)),
                      "cannot read '" << path << "': line " << firstLine << ": malformed face corner in '"
                                      << line.substr(i, 60) << "'");
        TMESH_REQUIRE(v != 0, "cannot read '" << path << "': line " << firstLine
                                              << ": vertex index 0 (OBJ indices start at 1, or count back from -1)");
        const long nvSoFar = long(points.size());
        long index = v > 0 ? v - 1 : nvSoFar + v;
        TMESH_REQUIRE(index >= 0 && index < (1L << 31) - 1,
                      "cannot read '" << path << "': line " << firstLine << ": vertex index " << v
                                      << " is out of range (" << nvSoFar << " vertices so far)");
        face.push_back(int(index));
        p = end;
        while (*p != 0 && !isSpace(*p)) ++p; // texture / normal indices are ignored
      }
      faces.push_back(std::move(face));
    }
  }
}

/// Checks what OpenMesh's binary STL reader trusts: a triangle count that does not match the file size makes it fall
/// back to ASCII ("contains no vertices"); that is reported as a truncated file naming both sizes.
void precheckStl(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  TMESH_REQUIRE(in, "cannot read '" << path << "': cannot open the file");
  in.seekg(0, std::ios::end);
  const long long size = in.tellg();
  in.seekg(0);
  char head[84] = {};
  in.read(head, 84);
  if (std::string(head, std::min<long long>(size, 5)) == "solid") return; // ASCII (or a binary one that says so)
  TMESH_REQUIRE(size >= 84, "cannot read '" << path << "': too short for a binary STL file (" << size
                                            << " bytes, the header alone has 84)");
  uint32_t n = 0;
  std::memcpy(&n, head + 80, 4);
  TMESH_REQUIRE(84 + 50 * (long long)n == size, "cannot read '" << path << "': the binary STL header claims " << n
                                                                << " triangles (" << 84 + 50 * (long long)n
                                                                << " bytes) but the file has " << size
                                                                << " bytes (truncated or not an STL file)");
}

// PLY scalar types; kPlySize gives their sizes in bytes.
enum PlyType { kPlyNone, kPlyI8, kPlyU8, kPlyI16, kPlyU16, kPlyI32, kPlyU32, kPlyF32, kPlyF64 };
constexpr int kPlySize[] = {0, 1, 1, 2, 2, 4, 4, 4, 8};

PlyType plyType(const std::string& s) {
  static const std::pair<const char*, PlyType> names[] = {
      {"char", kPlyI8},   {"int8", kPlyI8},     {"uchar", kPlyU8},   {"uint8", kPlyU8},
      {"short", kPlyI16}, {"int16", kPlyI16},   {"ushort", kPlyU16}, {"uint16", kPlyU16},
      {"int", kPlyI32},   {"int32", kPlyI32},   {"uint", kPlyU32},   {"uint32", kPlyU32},
      {"float", kPlyF32}, {"float32", kPlyF32}, {"double", kPlyF64}, {"float64", kPlyF64}};
  for (const auto& [name, type] : names)
    if (s == name) return type;
  return kPlyNone;
}

template <class T> double plyValue(const unsigned char* bytes) {
  T v;
  std::memcpy(&v, bytes, sizeof(T));
  return double(v);
}

struct PlyProperty {
  std::string name;
  PlyType type = kPlyNone;      // the scalar's, or the list items'
  PlyType countType = kPlyNone; // list properties only
};
struct PlyElement {
  std::string name;
  long long count = 0;
  std::vector<PlyProperty> props;
};

#define PLY_REQUIRE(cond, msg) TMESH_REQUIRE(cond, "cannot read '" << path << "': " << msg)

/// The PLY header at the start of `data` (the whole file), validated: text only, known keywords and types. Returns
/// its elements; `pos` is left at the first byte after the end_header line and `format` is 0 (ascii), 1 (binary
/// little endian) or 2 (binary big endian).
std::vector<PlyElement> readPlyHeader(const std::string& path, const std::string& data, size_t& pos, int& format) {
  int lineNo = 0;
  bool ended = false;
  std::vector<PlyElement> elements;
  while (!ended) {
    const size_t eol = data.find('\n', pos);
    PLY_REQUIRE(eol != std::string::npos && eol < (1u << 20),
                (eol == std::string::npos && data.size() < (1u << 20)
                     ? "the PLY header has no end_header line (truncated file?)"
                     : "no end_header in the first MiB (not a PLY file?)"));
    std::string line = data.substr(pos, eol - pos);
    pos = eol + 1;
    ++lineNo;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (lineNo == 1) {
      PLY_REQUIRE(line == "ply", "not a PLY file (the first line is not 'ply')");
      continue;
    }
    for (unsigned char c : line)
      PLY_REQUIRE((c >= 0x20 && c < 0x7f) || c == '\t', "line " << lineNo << " of the PLY header contains the byte 0x"
                                                                << std::hex << int(c) << std::dec
                                                                << " (a garbled header, not text)");
    std::istringstream ls(line);
    std::vector<std::string> t;
    for (std::string w; ls >> w;)
      t.push_back(w);
    if (t.empty() || t[0] == "comment" || t[0] == "obj_info") continue;
    const std::string where = "line " + std::to_string(lineNo) + " of the PLY header ('" + line.substr(0, 60) + "')";
    if (t[0] == "format") {
      PLY_REQUIRE(format < 0 && elements.empty(), where << ": the format line must come once, before the elements");
      const char* fmts[] = {"ascii", "binary_little_endian", "binary_big_endian"};
      for (int k = 0; k < 3; ++k)
        if (t.size() == 3 && t[1] == fmts[k] && t[2] == "1.0") format = k;
      PLY_REQUIRE(format >= 0, where << ": unsupported format (ascii, binary_little_endian or binary_big_endian 1.0)");
    } else if (t[0] == "element") {
      PLY_REQUIRE(format >= 0, where << ": an element before the format line");
      char* end = nullptr;
      errno = 0;
      const long long count = t.size() == 3 ? std::strtoll(t[2].c_str(), &end, 10) : -1;
      PLY_REQUIRE(t.size() == 3 && *end == 0 && errno == 0 && count >= 0 && count < (1LL << 31),
                  where << ": malformed PLY element line (expected 'element NAME COUNT')");
      for (const auto& e : elements)
        PLY_REQUIRE(e.name != t[1], where << ": a second '" << t[1] << "' element");
      elements.push_back({t[1], count, {}});
    } else if (t[0] == "property") {
      PLY_REQUIRE(!elements.empty(), where << ": a property before any element");
      PlyProperty p;
      if (t.size() == 5 && t[1] == "list") {
        p = {t[4], plyType(t[3]), plyType(t[2])};
        PLY_REQUIRE(p.countType != kPlyNone && p.countType < kPlyF32 && p.type != kPlyNone,
                    where << ": unknown types (a list needs an integer count type and a known item type)");
      } else {
        PLY_REQUIRE(t.size() == 3 && plyType(t[1]) != kPlyNone, where << ": malformed property or unknown type");
        p = {t[2], plyType(t[1]), kPlyNone};
      }
      for (const auto& q : elements.back().props)
        PLY_REQUIRE(q.name != p.name, where << ": a second '" << p.name << "'");
      elements.back().props.push_back(p);
    } else if (t[0] == "end_header") {
      PLY_REQUIRE(t.size() == 1, where << ": malformed end_header");
      ended = true;
    } else {
      PLY_REQUIRE(false, where << ": unknown keyword '" << t[0].substr(0, 20) << "'");
    }
  }
  PLY_REQUIRE(format >= 0, "the PLY header has no format line");
  return elements;
}

/// What readPly reads: indices of the vertex and face elements (-1: none) and of their x, y, z and vertex index
/// properties.
struct PlyLayout {
  int vertexElement = -1, faceElement = -1, xyz[3] = {-1, -1, -1}, indices = -1;
};

/// The elements and properties to read, with each element's size checked against the `rest` bytes after the header.
PlyLayout plyLayout(const std::string& path, const std::vector<PlyElement>& elements, int format, long long rest) {
  PlyLayout l;
  for (int e = 0; e < int(elements.size()); ++e) {
    const PlyElement& el = elements[e];
    PLY_REQUIRE(!el.props.empty() || el.count == 0, "the PLY element '" << el.name << "' has no properties");
    long long minBytes = 0; // per item: binary, its bytes without list items; ASCII, one byte per token
    for (int k = 0; k < int(el.props.size()); ++k) {
      const PlyProperty& p = el.props[k];
      minBytes += format == 0 ? 1 : kPlySize[p.countType != kPlyNone ? p.countType : p.type];
      if (el.name == "vertex" && p.countType == kPlyNone)
        for (int c = 0; c < 3; ++c)
          if (p.name == std::string(1, char('x' + c))) l.xyz[c] = k;
      if (el.name == "face" && p.countType != kPlyNone && (p.name == "vertex_indices" || p.name == "vertex_index")) {
        PLY_REQUIRE(p.type < kPlyF32, "the face element's " << p.name << " must have an integer item type");
        l.indices = k;
      }
    }
    PLY_REQUIRE(el.count * minBytes <= rest,
                "the header claims " << el.count << " " << el.name << " elements (at least " << el.count * minBytes
                                     << " bytes), but only " << rest << " bytes follow it (truncated file?)");
    if (el.name == "vertex") l.vertexElement = e;
    if (el.name == "face") l.faceElement = e;
  }
  PLY_REQUIRE(l.vertexElement >= 0, "the PLY header has no vertex element");
  PLY_REQUIRE(l.xyz[0] >= 0 && l.xyz[1] >= 0 && l.xyz[2] >= 0, "the PLY vertex element has no x, y and z properties");
  PLY_REQUIRE(l.faceElement < 0 || l.indices >= 0, "the PLY face element has no vertex_indices list");
  return l;
}

/// The values of the PLY data read one at a time from `pos` on, every read bounds-checked.
class PlyValueReader {
public:
  PlyValueReader(const std::string& path, const std::string& data, size_t& pos, int format)
      : path(path), data(data), pos(pos), format(format) {}

  std::string context; // element and item, for messages

  // reads one value of type `type`: binary (byte-swapped if needed) or one ASCII token; integers stay exact
  double read(PlyType type) {
    if (format == 0) {
      while (pos < data.size() && std::isspace((unsigned char)data[pos]))
        ++pos;
      PLY_REQUIRE(pos < data.size(), "the file ends inside " << context << " (truncated file?)");
      const size_t b = pos;
      while (pos < data.size() && !std::isspace((unsigned char)data[pos]))
        ++pos;
      token.assign(data, b, pos - b);
      char* end = nullptr;
      errno = 0;
      const double v =
          type < kPlyF32 ? double(std::strtoll(token.c_str(), &end, 10)) : std::strtod(token.c_str(), &end);
      PLY_REQUIRE(end != token.c_str() && *end == 0 && (type >= kPlyF32 || errno == 0),
                  "malformed value '" << token.substr(0, 20) << "' in " << context);
      return type == kPlyF32 ? double(float(v)) : v; // the value a binary file of the same header would hold
    }
    const int n = kPlySize[type];
    PLY_REQUIRE(pos + n <= data.size(), "the file ends inside " << context << " (truncated file?)");
    unsigned char b[8];
    std::memcpy(b, data.data() + pos, n);
    pos += n;
    if (swap) std::reverse(b, b + n);
    switch (type) {
    case kPlyI8: return plyValue<int8_t>(b);
    case kPlyU8: return plyValue<uint8_t>(b);
    case kPlyI16: return plyValue<int16_t>(b);
    case kPlyU16: return plyValue<uint16_t>(b);
    case kPlyI32: return plyValue<int32_t>(b);
    case kPlyU32: return plyValue<uint32_t>(b);
    case kPlyF32: return plyValue<float>(b);
    default: return plyValue<double>(b);
    }
  }

private:
  static bool swapFor(int format) {
    const uint16_t probe = 1;
    return format == 2 ? *reinterpret_cast<const uint8_t*>(&probe) == 1
                       : *reinterpret_cast<const uint8_t*>(&probe) == 0;
  }

  const std::string& path;
  const std::string& data;
  size_t& pos;
  const int format;
  const bool swap = swapFor(format);
  std::string token;
};

/// The data after the header: the vertex element's x, y, z into `points`, the face element's index lists into
/// `faces`; every other element and property is read and skipped.
void readPlyData(const std::string& path, PlyValueReader& reader, const std::vector<PlyElement>& elements,
                 const PlyLayout& l, std::vector<Eigen::Vector3d>& points, std::vector<std::vector<int>>& faces) {
  std::string& context = reader.context;
  for (int e = 0; e < int(elements.size()); ++e) {
    const PlyElement& el = elements[e];
    if (e == l.vertexElement) points.reserve(size_t(std::min(el.count, 1LL << 20))); // grows with the data read
    if (e == l.faceElement) faces.reserve(size_t(std::min(el.count, 1LL << 20)));
    for (long long i = 0; i < el.count; ++i) {
      context = el.name + " " + std::to_string(i) + " of " + std::to_string(el.count);
      Eigen::Vector3d p(0, 0, 0);
      for (int k = 0; k < int(el.props.size()); ++k) {
        const PlyProperty& pr = el.props[k];
        if (pr.countType == kPlyNone) {
          const double v = reader.read(pr.type);
          if (e == l.vertexElement)
            for (int c = 0; c < 3; ++c)
              if (k == l.xyz[c]) p[c] = v;
          continue;
        }
        const double n = reader.read(pr.countType);
        PLY_REQUIRE(n >= 0 && n < 1e6, "list length " << n << " in " << context);
        const bool keep = e == l.faceElement && k == l.indices;
        if (keep) faces.emplace_back();
        for (long long j = 0; j < (long long)n; ++j) {
          const double v = reader.read(pr.type);
          if (!keep) continue;
          PLY_REQUIRE(v >= -2147483648.0 && v <= 2147483647.0,
                      "vertex index " << v << " in " << context << " is out of range");
          faces.back().push_back(int(v));
        }
      }
      if (e == l.vertexElement) points.push_back(p);
    }
  }
}

/// Strict PLY reader (format 1.0: ascii, binary_little_endian, binary_big_endian). OpenMesh's PLY reader dies with
/// SIGSEGV on a garbled header and allocates from counts it never checks, so PLY is read here: the whole header is
/// validated first (text only, known keywords and types, counts against the bytes that follow it), then the vertex
/// element's x, y, z and the face element's vertex_indices (or vertex_index) lists are read with every read
/// bounds-checked; any other element or property is skipped. Data after the last element is an error.
void readPly(const std::string& path, std::vector<Eigen::Vector3d>& points, std::vector<std::vector<int>>& faces) {
  std::ifstream in(path, std::ios::binary);
  PLY_REQUIRE(in, "cannot open the file");
  const std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // --- header
  size_t pos = 0;
  int format = -1; // 0 ascii, 1 little endian, 2 big endian
  const std::vector<PlyElement> elements = readPlyHeader(path, data, pos, format);
  // --- what we read, and sizes against the file
  const PlyLayout layout = plyLayout(path, elements, format, (long long)(data.size() - pos));
  // --- data
  PlyValueReader reader(path, data, pos, format);
  readPlyData(path, reader, elements, layout, points, faces);
  while (pos < data.size() && (std::isspace((unsigned char)data[pos]) || (format > 0 && data[pos] == 0)))
    ++pos;
  PLY_REQUIRE(pos == data.size(), data.size() - pos << " bytes follow the last element (the header does not "
                                                       "describe the data)");
}
#undef PLY_REQUIRE

} // namespace

void readMeshFile(const std::string& path, RowMatrixXd& V, std::vector<std::vector<int>>& faces) {
  namespace fs = std::filesystem;
  std::error_code ec;
  TMESH_REQUIRE(fs::exists(path, ec), "cannot read '" << path << "': no such file");
  TMESH_REQUIRE(fs::is_regular_file(path, ec), "cannot read '" << path << "': not a regular file");
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  TMESH_REQUIRE(ext == ".obj" || ext == ".off" || ext == ".ply" || ext == ".stl",
                "cannot read '" << path << "': unsupported format '" << ext << "' (use .obj, .off, .ply or .stl)");
  SoupImporter importer;
  if (ext == ".off") {
    readOff(path, importer.points, importer.faces);
  } else if (ext == ".obj") {
    readObj(path, importer.points, importer.faces);
  } else if (ext == ".ply") {
    readPly(path, importer.points, importer.faces);
  } else {
    precheckStl(path);
    OpenMesh::IO::Options opt;
    bool ok = OpenMesh::IO::IOManager().read(path, importer, opt);
    TMESH_REQUIRE(ok, "cannot read '" << path << "': the file is malformed or truncated");
  }
  TMESH_REQUIRE(!importer.points.empty(), "cannot read '" << path << "': the file contains no vertices");
  // OpenMesh's ASCII STL reader drops an incomplete last facet silently; with none complete, say so.
  TMESH_REQUIRE(ext != ".stl" || !importer.faces.empty(),
                "cannot read '" << path << "': the STL file contains no complete facet (truncated file?)");
  const int nv = int(importer.points.size());
  V.resize(nv, 3);
  for (int i = 0; i < nv; ++i) V.row(i) = importer.points[i].transpose();
  for (size_t f = 0; f < importer.faces.size(); ++f)
    for (int v : importer.faces[f])
      TMESH_REQUIRE(v >= 0 && v < nv, "cannot read '" << path << "': face " << f << " references vertex " << v
                                                      << ", but the file has " << nv << " vertices");
  faces = std::move(importer.faces);
}

RowMatrixXi trianglesFromPolygons(const std::vector<std::vector<int>>& faces, bool triangulate) {
  size_t count = 0;
  for (size_t f = 0; f < faces.size(); ++f) {
    const auto& p = faces[f];
    TMESH_REQUIRE(p.size() >= 3, "face " << f << " has " << p.size() << " corners; a face needs at least 3");
    TMESH_REQUIRE(triangulate || p.size() == 3,
                  "face " << f << " has " << p.size() << " corners, but triangles are required (triangulate first)");
    count += p.size() - 2;
  }
  RowMatrixXi F(int(count), 3);
  int row = 0;
  for (const auto& p : faces)
    for (size_t k = 1; k + 1 < p.size(); ++k) F.row(row++) << p[0], p[k], p[k + 1];
  return F;
}

} // namespace tmesh
