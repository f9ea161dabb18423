#include "igasa/synth/obj.hpp"

#include <charconv>
#include <cstdlib>
#include <unordered_map>

namespace igasa::synth {
namespace {

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }

/// Cursor over one line; from_chars keeps parsing locale-independent and fast on multi-megabyte models.
struct Cursor {
  const char* p;
  const char* e;
  void skip() {
    while (p < e && is_space(*p)) ++p;
  }
  bool done() {
    skip();
    return p >= e;
  }
  std::string_view word() {
    skip();
    const char* s = p;
    while (p < e && !is_space(*p)) ++p;
    return {s, static_cast<std::size_t>(p - s)};
  }
  bool number(float& out) {
    skip();
    if (p < e && *p == '+') ++p;  // from_chars rejects a leading '+', some exporters write it
    const auto r = std::from_chars(p, e, out);
    if (r.ec != std::errc()) return false;
    p = r.ptr;
    return true;
  }
  /// Rest of the line with surrounding blanks removed (names may contain spaces).
  std::string_view rest() {
    skip();
    const char* q = e;
    while (q > p && is_space(q[-1])) --q;
    return {p, static_cast<std::size_t>(q - p)};
  }
};

template <typename F>
void for_each_line(std::string_view text, F&& f) {
  const char* p = text.data();
  const char* end = p + text.size();
  while (p < end) {
    const char* q = p;
    while (q < end && *q != '\n') ++q;
    Cursor c{p, q};
    f(c);
    p = q < end ? q + 1 : q;
  }
}

}  // namespace

ObjMesh parse_obj(std::string_view text) {
  ObjMesh m;
  std::unordered_map<std::string, int> mat_index;
  int current = -1;
  std::vector<int> poly;
  for_each_line(text, [&](Cursor& c) {
    const std::string_view tag = c.word();
    if (tag == "v") {
      float x = 0, y = 0, z = 0;
      if (c.number(x) && c.number(y) && c.number(z)) m.vertices.emplace_back(x, y, z);
      else m.vertices.emplace_back(0.f, 0.f, 0.f);  // keep numbering aligned with the file
    } else if (tag == "f") {
      poly.clear();
      bool bad = false;
      while (!c.done()) {
        const std::string_view tok = c.word();
        long idx = 0;
        const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), idx);
        if (r.ec != std::errc()) {
          bad = true;
          break;
        }
        const long nv = static_cast<long>(m.vertices.size());
        const long k = idx > 0 ? idx - 1 : nv + idx;  // negative indices count back from the last vertex
        if (idx == 0 || k < 0 || k >= nv) {
          bad = true;
          break;
        }
        poly.push_back(static_cast<int>(k));
      }
      if (bad || poly.size() < 3) {
        ++m.skipped_faces;
        return;
      }
      for (std::size_t i = 1; i + 1 < poly.size(); ++i) {
        m.triangles.emplace_back(poly[0], poly[i], poly[i + 1]);
        m.material.push_back(current);
      }
    } else if (tag == "usemtl") {
      const std::string name(c.rest());
      auto it = mat_index.find(name);
      if (it == mat_index.end()) {
        it = mat_index.emplace(name, static_cast<int>(m.material_names.size())).first;
        m.material_names.push_back(name);
      }
      current = it->second;
    } else if (tag == "mtllib") {
      m.mtllibs.emplace_back(c.rest());
    } else if (tag == "#igasa-simplified") {
      float v[8];
      for (float& x : v)
        if (!c.number(x)) return;
      if (!(v[0] > 0.f) || !(v[1] <= v[4] && v[2] <= v[5] && v[3] <= v[6]) || !(v[7] >= 0.f)) return;
      m.simplified_cell = v[0];
      m.source_box = Eigen::AlignedBox3f(Eigen::Vector3f(v[1], v[2], v[3]), Eigen::Vector3f(v[4], v[5], v[6]));
      m.source_triangles = static_cast<std::size_t>(v[7]);
    }
  });
  return m;
}

std::vector<ObjMaterial> parse_mtl(std::string_view text) {
  std::vector<ObjMaterial> out;
  for_each_line(text, [&](Cursor& c) {
    const std::string_view tag = c.word();
    if (tag == "newmtl") {
      out.emplace_back();
      out.back().name = std::string(c.rest());
      return;
    }
    if (out.empty()) return;
    ObjMaterial& m = out.back();
    if (tag == "Kd") {
      float r = 0, g = 0, b = 0;
      if (c.number(r) && c.number(g) && c.number(b)) m.kd = Eigen::Vector3f(r, g, b);
    } else if (tag == "d") {
      float d = 1;
      if (c.number(d)) m.dissolve = d;
    } else if (tag == "Tr") {
      float t = 0;
      if (c.number(t)) m.dissolve = 1.f - t;
    } else if (tag == "map_Kd") {
      m.textured = true;
    }
  });
  return out;
}

Surface classify_material(const ObjMaterial& m) {
  if (m.dissolve < 0.6f) return Surface::Transparent;
  const float lum = 0.2126f * m.kd.x() + 0.7152f * m.kd.y() + 0.0722f * m.kd.z();
  if (!m.textured && lum < 0.06f) return Surface::Dark;
  return Surface::Matte;
}

}  // namespace igasa::synth
