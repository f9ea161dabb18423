#include "igasa/synth/furniture.hpp"

#include "igasa/synth/rng.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <unordered_map>

#ifdef IGASA_SYNTH_HAVE_LIBZIP
#include <zip.h>
#include <zlib.h>
#endif

namespace igasa::synth {
namespace {

void append_utf8(std::string& out, std::uint32_t cp) {
  if (cp < 0x80) {
    out.push_back(static_cast<char>(cp));
  } else if (cp < 0x800) {
    out.push_back(static_cast<char>(0xC0 | (cp >> 6)));
    out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  } else if (cp < 0x10000) {
    out.push_back(static_cast<char>(0xE0 | (cp >> 12)));
    out.push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
    out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  } else {
    out.push_back(static_cast<char>(0xF0 | (cp >> 18)));
    out.push_back(static_cast<char>(0x80 | ((cp >> 12) & 0x3F)));
    out.push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
    out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  }
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

/// Decodes escapes of one logical line segment [p, e) into UTF-8; stops at an unescaped separator when @p key.
std::size_t decode(const std::string& s, std::size_t i, bool key, std::string& out) {
  std::uint32_t pending_high = 0;  // a UTF-16 high surrogate waiting for its low half
  while (i < s.size()) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (key && (c == '=' || c == ':' || c == ' ' || c == '\t' || c == '\f')) break;
    if (c == '\\' && i + 1 < s.size()) {
      const char n = s[i + 1];
      i += 2;
      std::uint32_t cp = 0;
      switch (n) {
        case 't': cp = '\t'; break;
        case 'n': cp = '\n'; break;
        case 'r': cp = '\r'; break;
        case 'f': cp = '\f'; break;
        case 'u': {
          std::uint32_t v = 0;
          int k = 0;
          for (; k < 4 && i < s.size() && hex_value(s[i]) >= 0; ++k, ++i) v = v * 16 + static_cast<std::uint32_t>(hex_value(s[i]));
          cp = v;
          break;
        }
        default: cp = static_cast<unsigned char>(n); break;
      }
      if (cp >= 0xD800 && cp < 0xDC00) {
        pending_high = cp;
        continue;
      }
      if (cp >= 0xDC00 && cp < 0xE000 && pending_high) {
        cp = 0x10000 + ((pending_high - 0xD800) << 10) + (cp - 0xDC00);
      }
      pending_high = 0;
      append_utf8(out, cp);
      continue;
    }
    append_utf8(out, c);  // ISO-8859-1: each byte is its own code point
    ++i;
  }
  return i;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::set<std::string> words_of(const std::string& name) {
  std::set<std::string> w;
  std::string cur;
  for (char c : lower(name)) {
    if (std::isalnum(static_cast<unsigned char>(c))) {
      cur.push_back(c);
    } else if (!cur.empty()) {
      w.insert(cur);
      cur.clear();
    }
  }
  if (!cur.empty()) w.insert(cur);
  return w;
}

bool any_of_words(const std::set<std::string>& w, std::initializer_list<const char*> keys) {
  for (const char* k : keys)
    if (w.count(k)) return true;
  return false;
}

float to_float(const std::string& s, float fallback) {
  float v = fallback;
  const char* b = s.data();
  const char* e = b + s.size();
  while (b < e && (*b == ' ' || *b == '\t')) ++b;
  if (b < e && *b == '+') ++b;
  const auto r = std::from_chars(b, e, v);
  return r.ec == std::errc() ? v : fallback;
}

}  // namespace

std::vector<std::pair<std::string, std::string>> parse_properties(std::string_view text) {
  std::vector<std::pair<std::string, std::string>> out;
  std::size_t p = 0;
  const std::size_t n = text.size();
  while (p < n) {
    // Gather one logical line: natural lines joined while they end in an odd number of backslashes.
    std::string line;
    bool first = true;
    for (;;) {
      std::size_t q = p;
      while (q < n && text[q] != '\n' && text[q] != '\r') ++q;
      std::string_view nat = text.substr(p, q - p);
      p = q;
      if (p < n && text[p] == '\r') ++p;
      if (p < n && text[p] == '\n') ++p;
      std::size_t s = 0;
      while (s < nat.size() && (nat[s] == ' ' || nat[s] == '\t' || nat[s] == '\f')) ++s;
      nat.remove_prefix(s);
      if (first && (nat.empty() || nat[0] == '#' || nat[0] == '!')) {
        line.clear();
        break;
      }
      first = false;
      std::size_t bs = 0;
      while (bs < nat.size() && nat[nat.size() - 1 - bs] == '\\') ++bs;
      if (bs % 2 == 1 && p < n) {
        line.append(nat.substr(0, nat.size() - 1));
        continue;
      }
      line.append(nat);
      break;
    }
    if (line.empty()) continue;
    std::string key, value;
    std::size_t i = decode(line, 0, true, key);
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\f')) ++i;
    if (i < line.size() && (line[i] == '=' || line[i] == ':')) ++i;
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\f')) ++i;
    decode(line, i, false, value);
    out.emplace_back(std::move(key), std::move(value));
  }
  return out;
}

const char* to_string(FurnitureClass c) {
  switch (c) {
    case FurnitureClass::Excluded: return "excluded";
    case FurnitureClass::Bed: return "bed";
    case FurnitureClass::Sofa: return "sofa";
    case FurnitureClass::Chair: return "chair";
    case FurnitureClass::Table: return "table";
    case FurnitureClass::Desk: return "desk";
    case FurnitureClass::Nightstand: return "nightstand";
    case FurnitureClass::Cabinet: return "cabinet";
    case FurnitureClass::Shelf: return "shelf";
    case FurnitureClass::KitchenLower: return "kitchen_lower";
    case FurnitureClass::KitchenUpper: return "kitchen_upper";
    case FurnitureClass::Appliance: return "appliance";
    case FurnitureClass::Toilet: return "toilet";
    case FurnitureClass::Washbasin: return "washbasin";
    case FurnitureClass::Bath: return "bath";
    case FurnitureClass::WallItem: return "wall_item";
    case FurnitureClass::FloorLamp: return "floor_lamp";
    case FurnitureClass::CeilingLamp: return "ceiling_lamp";
    case FurnitureClass::Plant: return "plant";
    case FurnitureClass::Clutter: return "clutter";
    case FurnitureClass::FloorClutter: return "floor_clutter";
    case FurnitureClass::Large: return "large";
    case FurnitureClass::Tree: return "tree";
    case FurnitureClass::Bush: return "bush";
    case FurnitureClass::Car: return "car";
    case FurnitureClass::StreetFurniture: return "street_furniture";
  }
  return "excluded";
}

std::string short_licence(const std::string& line) {
  const std::string l = lower(line);
  if (l.find("public domain") != std::string::npos || l.find("cc0") != std::string::npos ||
      l.find("cc-0") != std::string::npos)
    return "CC0-1.0";
  if (l.find("attribution") != std::string::npos) {
    if (l.find("united states") != std::string::npos) return "CC-BY-3.0-US";
    if (l.find("4.0") != std::string::npos) return "CC-BY-4.0";
    return "CC-BY-3.0";
  }
  if (l.find("gnu") != std::string::npos || l.find("gpl") != std::string::npos) return "GPL-2.0-or-later";
  return line.empty() ? "unknown" : line;
}

FurnitureClass classify(const FurnitureItem& it) {
  using C = FurnitureClass;
  const std::set<std::string> w = words_of(it.name);
  const std::string& cat = it.category;
  const float foot = std::max(it.width, it.depth);
  const float maxdim = std::max(foot, it.height);
  const float el = it.elevation;
  if (it.door_or_window || cat == "Characters" || cat == "Staircases" || cat == "Doors and windows") return C::Excluded;
  if (maxdim < 0.04f) return C::Excluded;  // below the 2.5 cm voxel: invisible, only costs loading time
  if (cat == "Vehicles") {
    if (any_of_words(w, {"car", "leon", "308", "scenic", "suv", "chevrolet", "van", "smart", "sedan", "beetle", "focus"}))
      return C::Car;
    return C::Excluded;
  }
  if (cat == "Exterior") {
    if (any_of_words(w, {"bush", "hedge"})) return C::Bush;
    if (it.height > 2.f && any_of_words(w, {"acacia", "bamboo", "ficus", "pine", "tree", "beech", "cypress", "maple",
                                            "poplar", "palm", "blossom"}))
      return C::Tree;
    if (any_of_words(w, {"bench", "trashcan", "hydrant", "mailbox", "fountain", "lantern", "rock", "cafe"}))
      return C::StreetFurniture;
    return C::Excluded;
  }
  if (cat == "Lights") {
    if (any_of_words(w, {"street", "park", "lamppost"})) return C::StreetFurniture;
    if (any_of_words(w, {"porch", "outdoor"})) return C::Excluded;
    if (el >= 1.2f) return any_of_words(w, {"wall", "spotlight", "track"}) ? C::WallItem : C::CeilingLamp;
    return it.height >= 1.f ? C::FloorLamp : C::Clutter;
  }
  if (any_of_words(w, {"plug", "switch", "socket", "bill", "ring", "pencil", "watch", "smoke", "intercom", "lock",
                       "carpet", "rug", "doormat", "tatami", "bathmat", "railing", "fence", "chimney", "pool", "swimming",
                       "crossing", "parking", "arrow", "rails", "slot", "container", "sidewalk", "dress", "trousers",
                       "short", "skirt", "jacket", "glove"}) &&
      !any_of_words(w, {"table"}))
    return C::Excluded;
  if (w.count("fan")) return el >= 1.5f ? C::CeilingLamp : C::Clutter;
  if (w.count("bedside")) return C::Nightstand;
  if (any_of_words(w, {"sofa", "couch"})) return C::Sofa;
  if (any_of_words(w, {"bed", "futon", "crib", "mattress"}) && foot >= 0.8f) return C::Bed;
  if (any_of_words(w, {"paper", "brush"})) return el >= 0.3f ? C::WallItem : C::Clutter;
  if (any_of_words(w, {"toilet", "toilets", "bidet", "urinal"})) return C::Toilet;
  if (w.count("head")) return C::WallItem;  // shower head and faucet
  if (any_of_words(w, {"washbasin", "basin", "vanity", "lavatory"})) return C::Washbasin;
  if (any_of_words(w, {"bath", "bathtub", "shower"})) return C::Bath;
  if (w.count("hood")) return C::KitchenUpper;
  if (cat == "Kitchen" && any_of_words(w, {"cabinet", "drawers", "island", "sink", "extension"}))
    return el >= 1.f ? C::KitchenUpper : C::KitchenLower;
  if (any_of_words(w, {"fridge", "refrigerator", "freezer", "oven", "stove", "cooker", "washing", "dryer",
                       "dishwasher", "heater", "furnace", "cooler", "boiler"})) {
    if (el >= 0.3f) return C::WallItem;
    return (foot >= 0.4f && it.height >= 0.5f) ? C::Appliance : C::Clutter;
  }
  if (any_of_words(w, {"tennis", "football", "pinball", "flipper"}) && foot > 1.f) return C::Large;
  if (any_of_words(w, {"changing", "dressing"})) return C::Cabinet;
  if (any_of_words(w, {"wardrobe", "cupboard", "dresser", "chest", "cabinet", "drawers", "closet", "safe", "locker",
                       "stand"}) && it.height >= 0.35f)
    return C::Cabinet;
  if (w.count("box") && it.height >= 0.8f && foot >= 1.f) return C::Cabinet;
  if (any_of_words(w, {"bookcase", "shelves", "shelf", "rack"})) return el >= 0.3f ? C::WallItem : C::Shelf;
  if (w.count("desk")) return C::Desk;
  if (w.count("table") && it.height >= 0.35f && foot >= 0.5f) return C::Table;
  if (any_of_words(w, {"chair", "armchair", "stool", "seat", "puff", "ottoman", "bench"})) return C::Chair;
  if (any_of_words(w, {"plant", "ficus", "flowers", "orchids", "yucca", "bamboo", "cactus", "tulips", "lily", "bonsai",
                       "spathiphyllum", "vase", "tree"}))
    return (it.height >= 0.5f && foot >= 0.3f) ? C::Plant : C::Clutter;
  if (w.count("radiator") || el >= 0.3f) return C::WallItem;
  if (maxdim <= 0.6f && it.height <= 0.5f) return C::Clutter;  // fits on a table or a counter
  if (maxdim <= 1.f && it.height <= 1.3f) return C::FloorClutter;
  if (it.height <= 2.6f && foot <= 3.5f) return C::Large;
  return C::Excluded;
}

std::vector<FurnitureItem> parse_catalogue(std::string_view properties, const std::string& catalogue_file,
                                           CatalogueInfo* info) {
  const auto kv = parse_properties(properties);
  std::map<int, std::map<std::string, std::string>> entries;  // ordered by catalogue index
  std::string cat_name, cat_licence;
  for (const auto& [k, v] : kv) {
    const std::size_t hash = k.rfind('#');
    if (hash == std::string::npos) {
      if (k == "name") cat_name = v;
      else if (k == "license") cat_licence = v;
      continue;
    }
    int idx = 0;
    const auto r = std::from_chars(k.data() + hash + 1, k.data() + k.size(), idx);
    if (r.ec != std::errc() || r.ptr != k.data() + k.size()) continue;
    entries[idx][k.substr(0, hash)] = v;
  }
  const std::string lic = short_licence(cat_licence);
  if (info) {
    info->file = catalogue_file;
    info->name = cat_name;
    info->licence = lic;
    info->licence_text = cat_licence;
    info->entries = entries.size();
  }
  std::vector<FurnitureItem> items;
  const std::string base = std::filesystem::path(catalogue_file).filename().string();
  for (const auto& [idx, e] : entries) {
    auto get = [&](const char* key) -> std::string {
      const auto it = e.find(key);
      return it == e.end() ? std::string() : it->second;
    };
    FurnitureItem it;
    it.id = get("id");
    it.name = get("name");
    it.category = get("category");
    it.creator = get("creator");
    it.catalogue = base;
    it.licence = lic;
    it.model_path = get("model");
    while (!it.model_path.empty() && it.model_path.front() == '/') it.model_path.erase(0, 1);
    it.width = to_float(get("width"), 0.f) * 0.01f;
    it.depth = to_float(get("depth"), 0.f) * 0.01f;
    it.height = to_float(get("height"), 0.f) * 0.01f;
    it.elevation = to_float(get("elevation"), 0.f) * 0.01f;
    const float drop = to_float(get("dropOnTopElevation"), -100.f);
    it.drop_on_top = drop >= 0.f ? drop * 0.01f : -1.f;
    it.door_or_window = get("doorOrWindow") == "true";
    const std::string rot = get("modelRotation");
    if (!rot.empty()) {
      float m[9];
      int got = 0;
      const char* p = rot.data();
      const char* end = p + rot.size();
      while (got < 9 && p < end) {
        while (p < end && (*p == ' ' || *p == ',')) ++p;
        const auto rr = std::from_chars(p, end, m[got]);
        if (rr.ec != std::errc()) break;
        p = rr.ptr;
        ++got;
      }
      if (got == 9) {
        it.has_rotation = true;
        it.model_rotation << m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8];
      }
    }
    if (it.model_path.empty() || !(it.width > 0.f) || !(it.depth > 0.f) || !(it.height > 0.f)) {
      it.cls = FurnitureClass::Excluded;
    } else {
      it.cls = classify(it);
    }
    items.push_back(std::move(it));
  }
  return items;
}

Eigen::AlignedBox3f model_source_box(const ObjMesh& obj, const FurnitureItem& item) {
  if (!obj.source_box.isEmpty()) return obj.source_box;  // a pre-simplified model keeps its source's bounds
  Eigen::AlignedBox3f box;
  for (const auto& t : obj.triangles)
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f& p = obj.vertices[static_cast<std::size_t>(t[k])];
      box.extend(item.has_rotation ? Eigen::Vector3f(item.model_rotation * p) : p);
    }
  return box;
}

namespace {
/// The catalogue's placement of a model: per-axis scale to the catalogue size, the centre and floor it is moved from.
struct ModelFrame {
  Eigen::Vector3f s, c;
  float ymin;
};

ModelFrame model_frame(const Eigen::AlignedBox3f& box, const FurnitureItem& item) {
  const Eigen::Vector3f ext = box.sizes();
  // OBJ axes: x = width, y = height, z = depth (front +z); scale each to the catalogue size like Sweet Home 3D does.
  const Eigen::Vector3f target(item.width, item.height, item.depth);
  ModelFrame f;
  for (int k = 0; k < 3; ++k) f.s[k] = ext[k] > 1e-9f ? target[k] / ext[k] : 1.f;
  f.c = box.center();
  f.ymin = box.min().y();
  return f;
}
}  // namespace

float model_cell(FurnitureClass cls) {
  // 1 cm indoors (well under the 2.5 cm voxel); outdoors LiDAR spacing is several cm at best: 3 cm for cars and
  // street items, 5 cm for vegetation (the heaviest meshes, up to ~1 M triangles each).
  if (cls == FurnitureClass::Tree || cls == FurnitureClass::Bush) return 0.05f;
  if (cls == FurnitureClass::Car || cls == FurnitureClass::StreetFurniture) return 0.03f;
  return 0.01f;
}

TriMesh normalize_model(const ObjMesh& obj, const std::vector<ObjMaterial>& materials, const FurnitureItem& item,
                        float cell) {
  TriMesh m;
  if (obj.triangles.empty()) return m;
  std::unordered_map<std::string, Surface> by_name;
  for (const auto& mat : materials) by_name[mat.name] = classify_material(mat);
  const ModelFrame f = model_frame(model_source_box(obj, item), item);
  m.vertices.reserve(obj.vertices.size());
  for (const auto& v : obj.vertices) {
    const Eigen::Vector3f p = item.has_rotation ? Eigen::Vector3f(item.model_rotation * v) : v;
    const float x = (p.x() - f.c.x()) * f.s.x(), y = (p.y() - f.ymin) * f.s.y(), z = (p.z() - f.c.z()) * f.s.z();
    m.vertices.emplace_back(x, -z, y);  // Y-up -> Z-up; the front (+z) ends up facing -y
  }
  m.triangles = obj.triangles;
  m.surfaces.resize(obj.triangles.size(), Surface::Matte);
  for (std::size_t i = 0; i < obj.triangles.size(); ++i) {
    const int mi = i < obj.material.size() ? obj.material[i] : -1;
    if (mi < 0 || static_cast<std::size_t>(mi) >= obj.material_names.size()) continue;
    const auto it = by_name.find(obj.material_names[static_cast<std::size_t>(mi)]);
    if (it != by_name.end()) m.surfaces[i] = it->second;
  }
  // A model pre-simplified on this grid or a coarser one is kept as it is (clustering again would merge more).
  return cell > 0.f && !(obj.simplified_cell >= cell) ? cluster_vertices(m, cell) : m;
}

namespace {
const char* const kSurfaceMtl = "igasa_surfaces.mtl";

std::string surface_mtl_text() {
  // One material per Surface, with values classify_material maps back to it.
  return "# surface classes of igasa's pre-simplified furniture (classify_material reads them back)\n"
         "newmtl igasa_matte\nKd 0.8 0.8 0.8\nd 1\n"
         "newmtl igasa_dark\nKd 0.02 0.02 0.02\nd 1\n"
         "newmtl igasa_transparent\nKd 0.8 0.8 0.8\nd 0.2\n";
}

std::string simplified_obj_text(const TriMesh& mesh, const Eigen::AlignedBox3f& source_box, const FurnitureItem& item,
                                float cell, std::size_t source_triangles) {
  const ModelFrame f = model_frame(source_box, item);
  const Eigen::Matrix3f inv = item.has_rotation ? Eigen::Matrix3f(item.model_rotation.inverse()) : Eigen::Matrix3f::Identity();
  std::string out;
  out.reserve(mesh.vertices.size() * 32 + mesh.triangles.size() * 24 + 256);
  char buf[160];
  const auto lo = source_box.min(), hi = source_box.max();
  std::snprintf(buf, sizeof buf, "#igasa-simplified %.9g %.9g %.9g %.9g %.9g %.9g %.9g %zu\n", static_cast<double>(cell),
                static_cast<double>(lo.x()), static_cast<double>(lo.y()), static_cast<double>(lo.z()),
                static_cast<double>(hi.x()), static_cast<double>(hi.y()), static_cast<double>(hi.z()), source_triangles);
  out += buf;
  out += "mtllib ";
  out += kSurfaceMtl;
  out += "\n";
  for (const auto& v : mesh.vertices) {
    // normalize_model's placement undone: back to the file's frame, so the catalogue entry places it as before
    const Eigen::Vector3f p(v.x() / f.s.x() + f.c.x(), v.z() / f.s.y() + f.ymin, -v.y() / f.s.z() + f.c.z());
    const Eigen::Vector3f q = inv * p;
    std::snprintf(buf, sizeof buf, "v %.7g %.7g %.7g\n", static_cast<double>(q.x()), static_cast<double>(q.y()),
                  static_cast<double>(q.z()));
    out += buf;
  }
  static const char* const names[] = {"igasa_matte", "igasa_dark", "igasa_transparent"};
  int current = -1;
  for (std::size_t i = 0; i < mesh.triangles.size(); ++i) {
    const int sc = static_cast<int>(mesh.surfaces[i]);
    if (sc != current) {
      out += "usemtl ";
      out += names[sc];
      out += "\n";
      current = sc;
    }
    const auto& t = mesh.triangles[i];
    std::snprintf(buf, sizeof buf, "f %d %d %d\n", t[0] + 1, t[1] + 1, t[2] + 1);
    out += buf;
  }
  return out;
}
}  // namespace

// ---------------------------------------------------------------------------------------------------------------

struct FurnitureLibrary::Impl {
  struct Archive {
    std::string path;
#ifdef IGASA_SYNTH_HAVE_LIBZIP
    zip_t* z = nullptr;
#endif
    std::mutex m;  // libzip handles are not thread-safe
    // entry name -> (index, compressed bytes), filled once at load (read-only afterwards)
    std::unordered_map<std::string, std::pair<std::uint64_t, std::uint64_t>> entries;
  };
  std::vector<std::unique_ptr<Archive>> archives;
  struct Entry {
    std::shared_ptr<const FurnitureModel> model;
    std::uint64_t last_use = 0;
    std::size_t triangles = 0;
  };
  std::mutex cache_m;
  std::unordered_map<int, Entry> cache;
  std::uint64_t clock = 0;
  std::size_t budget = 6000000;
  std::size_t held = 0;

  bool read(std::size_t archive, const std::string& name, std::string& out) {
#ifdef IGASA_SYNTH_HAVE_LIBZIP
    Archive& a = *archives[archive];
    std::lock_guard<std::mutex> lock(a.m);
    if (!a.z) return false;
    const zip_int64_t idx = zip_name_locate(a.z, name.c_str(), 0);
    if (idx < 0) return false;
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_stat_index(a.z, static_cast<zip_uint64_t>(idx), 0, &st) != 0 || !(st.valid & ZIP_STAT_SIZE)) return false;
    zip_file_t* f = zip_fopen_index(a.z, static_cast<zip_uint64_t>(idx), 0);
    if (!f) return false;
    out.resize(static_cast<std::size_t>(st.size));
    const zip_int64_t got = zip_fread(f, out.data(), st.size);
    zip_fclose(f);
    return got == static_cast<zip_int64_t>(st.size);
#else
    (void)archive;
    (void)name;
    (void)out;
    return false;
#endif
  }

  void evict(int keep) {
    while (held > budget && cache.size() > 1) {
      auto victim = cache.end();
      for (auto it = cache.begin(); it != cache.end(); ++it)
        if (it->first != keep && (victim == cache.end() || it->second.last_use < victim->second.last_use)) victim = it;
      if (victim == cache.end()) return;
      held -= victim->second.triangles;
      cache.erase(victim);
    }
  }
};

FurnitureLibrary::FurnitureLibrary() : impl_(std::make_unique<Impl>()) {}

FurnitureLibrary::~FurnitureLibrary() {
#ifdef IGASA_SYNTH_HAVE_LIBZIP
  for (auto& a : impl_->archives)
    if (a->z) zip_close(a->z);
#endif
}

std::string FurnitureLibrary::default_dir() { return "/usr/share/sweethome3d/furniture"; }

bool FurnitureLibrary::zip_supported() {
#ifdef IGASA_SYNTH_HAVE_LIBZIP
  return true;
#else
  return false;
#endif
}

std::shared_ptr<FurnitureLibrary> FurnitureLibrary::load(const std::string& dir, std::string* error) {
  auto fail = [&](const std::string& why) -> std::shared_ptr<FurnitureLibrary> {
    if (error) *error = why;
    return nullptr;
  };
  if (!zip_supported()) return fail("igasa_synth was built without libzip; furniture archives cannot be read");
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) return fail("not a folder: " + dir);
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec))
    if (e.is_regular_file() && e.path().extension() == ".sh3f") files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  if (files.empty()) return fail("no *.sh3f furniture archive in " + dir);
  std::shared_ptr<FurnitureLibrary> lib(new FurnitureLibrary());
#ifdef IGASA_SYNTH_HAVE_LIBZIP
  for (const auto& f : files) {
    int err = 0;
    zip_t* z = zip_open(f.c_str(), ZIP_RDONLY, &err);
    if (!z) continue;
    auto a = std::make_unique<Impl::Archive>();
    a->path = f;
    a->z = z;
    lib->impl_->archives.push_back(std::move(a));
    const std::size_t ai = lib->impl_->archives.size() - 1;
    std::string props;
    if (!lib->impl_->read(ai, "PluginFurnitureCatalog.properties", props)) {
      zip_close(z);
      lib->impl_->archives.pop_back();  // archives and catalogues_ stay index-aligned
      continue;
    }
    auto& entries = lib->impl_->archives[ai]->entries;
    const zip_int64_t n = zip_get_num_entries(z, 0);
    for (zip_int64_t e = 0; e < n; ++e) {
      zip_stat_t st;
      zip_stat_init(&st);
      if (zip_stat_index(z, static_cast<zip_uint64_t>(e), 0, &st) != 0 || !(st.valid & ZIP_STAT_NAME)) continue;
      entries[st.name] = {static_cast<std::uint64_t>(e), (st.valid & ZIP_STAT_COMP_SIZE) ? st.comp_size : 0};
    }
    CatalogueInfo info;
    auto items = parse_catalogue(props, f, &info);
    for (auto& it : items) {
      if (!entries.count(it.model_path)) continue;  // a trimmed archive (write_subset) lacks the others' models
      it.archive = ai;
      lib->items_.push_back(std::move(it));
    }
    lib->catalogues_.push_back(info);
  }
#endif
  if (lib->items_.empty()) return fail("no readable furniture catalogue in " + dir);
  lib->by_class_.assign(static_cast<std::size_t>(FurnitureClass::StreetFurniture) + 1, {});
  for (std::size_t i = 0; i < lib->items_.size(); ++i)
    lib->by_class_[static_cast<std::size_t>(lib->items_[i].cls)].push_back(static_cast<int>(i));
  return lib;
}

const std::vector<int>& FurnitureLibrary::of_class(FurnitureClass c) const {
  return by_class_[static_cast<std::size_t>(c)];
}

void FurnitureLibrary::set_cache_budget(std::size_t triangles) {
  std::lock_guard<std::mutex> lock(impl_->cache_m);
  impl_->budget = triangles;
  impl_->evict(-1);
}

TriMesh FurnitureLibrary::load_mesh(int index, Eigen::AlignedBox3f* source_box, std::size_t* source_triangles) const {
  const FurnitureItem& item = items_[static_cast<std::size_t>(index)];
  std::string text;
  if (!impl_->read(item.archive, item.model_path, text)) return {};
  const ObjMesh obj = parse_obj(text);
  std::vector<ObjMaterial> mats;
  const std::string dir = std::filesystem::path(item.model_path).parent_path().generic_string();
  for (const auto& lib : obj.mtllibs) {
    std::string mtl;
    if (impl_->read(item.archive, dir.empty() ? lib : dir + "/" + lib, mtl)) {
      auto more = parse_mtl(mtl);
      mats.insert(mats.end(), more.begin(), more.end());
    }
  }
  if (source_box) *source_box = model_source_box(obj, item);
  if (source_triangles) *source_triangles = obj.source_triangles ? obj.source_triangles : obj.triangles.size();
  return normalize_model(obj, mats, item, model_cell(item.cls));
}

std::shared_ptr<const FurnitureModel> FurnitureLibrary::model(int index) const {
  if (index < 0 || static_cast<std::size_t>(index) >= items_.size()) return nullptr;
  {
    std::lock_guard<std::mutex> lock(impl_->cache_m);
    auto it = impl_->cache.find(index);
    if (it != impl_->cache.end()) {
      it->second.last_use = ++impl_->clock;
      return it->second.model;
    }
  }
  // Load outside the cache lock so other threads can use cached models meanwhile; the result only depends on the
  // archive contents, so whoever loads first, every caller sees the same model.
  std::shared_ptr<FurnitureModel> model;
  std::size_t tris = 0, source_tris = 0;
  TriMesh mesh = load_mesh(index, nullptr, &source_tris);
  if (!mesh.empty()) {
    model = std::make_shared<FurnitureModel>();
    model->source_triangles = source_tris;
    model->bvh = std::make_shared<TriangleBvh>(mesh);
    model->bounds = model->bvh->bounds();
    tris = mesh.size();
  }
  std::lock_guard<std::mutex> lock(impl_->cache_m);
  auto it = impl_->cache.find(index);
  if (it != impl_->cache.end()) {
    it->second.last_use = ++impl_->clock;
    return it->second.model;
  }
  Impl::Entry e;
  e.model = model;
  e.last_use = ++impl_->clock;
  e.triangles = tris;
  impl_->held += tris;
  impl_->cache.emplace(index, e);
  impl_->evict(index);
  return model;
}

// ---------------------------------------------------------------------------------------------------------------
// Trimmed libraries (a subset that fits a transfer limit)

namespace {
constexpr const char* kProperties = "PluginFurnitureCatalog.properties";

bool ends_with_mtl(const std::string& name) {
  if (name.size() < 4) return false;
  std::string ext = name.substr(name.size() - 4);
  for (auto& ch : ext) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return ext == ".mtl";
}

std::string parent_of(const std::string& entry) {
  const std::size_t slash = entry.rfind('/');
  return slash == std::string::npos ? std::string() : entry.substr(0, slash);
}

/// The entries a model needs in its archive: its OBJ, then the .mtl files beside it (materials decide glass and
/// mirrors; the archives keep one model per folder). Empty when the OBJ is absent.
template <typename Entries>
std::vector<std::string> model_entries(const Entries& entries, const std::string& model_path) {
  std::vector<std::string> out;
  if (!entries.count(model_path)) return out;
  out.push_back(model_path);
  const std::string dir = parent_of(model_path);
  for (const auto& kv : entries)
    if (ends_with_mtl(kv.first) && parent_of(kv.first) == dir) out.push_back(kv.first);
  return out;
}
}  // namespace

bool is_outdoor_class(FurnitureClass c) {
  return c == FurnitureClass::Tree || c == FurnitureClass::Bush || c == FurnitureClass::Car ||
         c == FurnitureClass::StreetFurniture;
}

std::vector<FurnitureClass> placed_classes(bool outdoor) {
  std::vector<FurnitureClass> out;
  for (int c = static_cast<int>(FurnitureClass::Bed); c <= static_cast<int>(FurnitureClass::StreetFurniture); ++c)
    if (is_outdoor_class(static_cast<FurnitureClass>(c)) == outdoor) out.push_back(static_cast<FurnitureClass>(c));
  return out;
}

std::uint64_t FurnitureLibrary::catalogue_bytes(std::size_t archive) const {
  if (archive >= impl_->archives.size()) return 0;
  const auto& e = impl_->archives[archive]->entries;
  const auto it = e.find(kProperties);
  return it == e.end() ? 0 : it->second.second;
}

std::uint64_t FurnitureLibrary::stored_bytes(int index) const {
  if (index < 0 || static_cast<std::size_t>(index) >= items_.size()) return 0;
  const FurnitureItem& item = items_[static_cast<std::size_t>(index)];
  const auto& e = impl_->archives[item.archive]->entries;
  std::uint64_t bytes = 0;
  for (const auto& name : model_entries(e, item.model_path)) bytes += e.at(name).second;
  return bytes;
}

std::string FurnitureLibrary::simplified_obj(int index) const {
  if (index < 0 || static_cast<std::size_t>(index) >= items_.size()) return {};
  Eigen::AlignedBox3f box;
  std::size_t source_tris = 0;
  const TriMesh mesh = load_mesh(index, &box, &source_tris);
  if (mesh.empty()) return {};
  const FurnitureItem& item = items_[static_cast<std::size_t>(index)];
  return simplified_obj_text(mesh, box, item, model_cell(item.cls), source_tris);
}

std::uint64_t FurnitureLibrary::simplified_bytes(int index) const { return simplified_text_bytes(simplified_obj(index)); }

std::uint64_t FurnitureLibrary::simplified_text_bytes(const std::string& obj_text) {
#ifdef IGASA_SYNTH_HAVE_LIBZIP
  if (obj_text.empty()) return 0;
  // Level 9 deflate, as write_subset stores both files (zlib's 6-byte wrapper aside; zip headers not counted, as
  // stored_bytes does not count them either).
  auto deflated = [](const std::string& text) -> std::uint64_t {
    uLongf n = compressBound(static_cast<uLong>(text.size()));
    std::vector<Bytef> buf(n);
    if (compress2(buf.data(), &n, reinterpret_cast<const Bytef*>(text.data()), static_cast<uLong>(text.size()), 9) !=
        Z_OK)
      return 0;
    return n;
  };
  static const std::uint64_t mtl = deflated(surface_mtl_text());  // each model folder carries one
  const std::uint64_t obj = deflated(obj_text);
  return obj ? obj + mtl : 0;
#else
  (void)obj_text;
  return 0;
#endif
}

bool FurnitureLibrary::write_subset(const std::vector<int>& items, const std::string& dir, std::string* error,
                                    bool simplified,
                                    const std::function<std::string(int)>& simplified_text) const {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return false;
  };
#ifdef IGASA_SYNTH_HAVE_LIBZIP
  std::map<std::size_t, std::set<std::string>> wanted;  // archive -> entry names, sorted for a stable layout
  std::map<std::size_t, std::map<std::string, int>> rewrite;  // archive -> model path -> entry it is simplified for
  for (int i : items) {
    if (i < 0 || static_cast<std::size_t>(i) >= items_.size()) return fail("write_subset: no entry " + std::to_string(i));
    const FurnitureItem& it = items_[static_cast<std::size_t>(i)];
    const auto names = model_entries(impl_->archives[it.archive]->entries, it.model_path);
    if (!simplified || names.empty()) {
      for (const auto& name : names) wanted[it.archive].insert(name);
      continue;
    }
    rewrite[it.archive].emplace(it.model_path, i);
  }
  if (simplified) {
    // A model file two chosen entries place differently (another rotation, so another source box) travels as it is.
    for (int i : items) {
      const FurnitureItem& it = items_[static_cast<std::size_t>(i)];
      auto& r = rewrite[it.archive];
      const auto f = r.find(it.model_path);
      if (f == r.end() || f->second == i) continue;
      const FurnitureItem& other = items_[static_cast<std::size_t>(f->second)];
      if (other.has_rotation != it.has_rotation || (it.has_rotation && other.model_rotation != it.model_rotation)) {
        for (const auto& name : model_entries(impl_->archives[it.archive]->entries, it.model_path))
          wanted[it.archive].insert(name);
        r.erase(f);
      }
    }
    for (const auto& kv : rewrite) wanted[kv.first];  // an archive is written even when all its models are rewritten
  }
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return fail("cannot create " + dir + ": " + ec.message());
  for (const auto& [ai, names] : wanted) {
    Impl::Archive& src = *impl_->archives[ai];
    const std::string out = (std::filesystem::path(dir) / std::filesystem::path(src.path).filename()).string();
    // Pre-simplified models: their OBJ texts (one surface-class .mtl per model folder) are made before the archive
    // lock is taken, since loading a model reads the archive too.
    std::vector<std::string> texts;  // complete before zip_source_buffer points into them; read at zip_close
    std::vector<std::pair<std::string, std::size_t>> made;  // entry name -> its text in texts
    std::set<std::string> mtl_dirs;
    const auto rw = rewrite.find(ai);
    if (rw != rewrite.end()) {
      for (const auto& [path, i] : rw->second) {
        texts.push_back(simplified_text ? simplified_text(i) : simplified_obj(i));
        if (texts.back().empty()) return fail("cannot load " + path + " from " + src.path);
        made.emplace_back(path, texts.size() - 1);
        const std::string d = parent_of(path);
        if (mtl_dirs.insert(d).second) {
          texts.push_back(surface_mtl_text());
          made.emplace_back(d.empty() ? std::string(kSurfaceMtl) : d + "/" + kSurfaceMtl, texts.size() - 1);
        }
      }
    }
    int zerr = 0;
    zip_t* dst = zip_open(out.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &zerr);
    if (!dst) return fail("cannot write " + out);
    std::lock_guard<std::mutex> lock(src.m);  // zip_close reads from the source archive
    std::vector<std::string> all(names.begin(), names.end());
    all.insert(all.begin(), kProperties);
    for (const auto& [name, k] : made) {
      zip_source_t* s = zip_source_buffer(dst, texts[k].data(), texts[k].size(), 0);
      const zip_int64_t idx = s ? zip_file_add(dst, name.c_str(), s, ZIP_FL_ENC_UTF_8) : -1;
      if (idx < 0 || zip_set_file_compression(dst, static_cast<zip_uint64_t>(idx), ZIP_CM_DEFLATE, 9) != 0) {
        if (s && idx < 0) zip_source_free(s);
        const std::string why = zip_strerror(dst);
        zip_discard(dst);
        return fail("cannot add " + name + " to " + out + ": " + why);
      }
    }
    for (const auto& name : all) {
      const auto e = src.entries.find(name);
      if (e == src.entries.end()) {
        zip_discard(dst);
        return fail(src.path + " has no entry " + name);
      }
      // start 0, length -1: the compressed data is copied as it is
      zip_source_t* s = zip_source_zip(dst, src.z, e->second.first, 0, 0, -1);
      if (!s || zip_file_add(dst, name.c_str(), s, ZIP_FL_ENC_UTF_8) < 0) {
        if (s) zip_source_free(s);
        const std::string why = zip_strerror(dst);
        zip_discard(dst);
        return fail("cannot copy " + name + " into " + out + ": " + why);
      }
    }
    if (zip_close(dst) != 0) {
      const std::string why = zip_strerror(dst);
      zip_discard(dst);
      return fail("cannot write " + out + ": " + why);
    }
  }
  return true;
#else
  (void)items;
  (void)dir;
  (void)simplified;
  (void)simplified_text;
  return fail("igasa_synth was built without libzip; furniture archives cannot be written");
#endif
}

std::vector<int> choose_subset(const FurnitureLibrary& lib, const std::vector<FurnitureClass>& classes,
                               std::uint64_t budget_bytes, std::uint64_t seed,
                               const std::function<std::uint64_t(int)>& bytes_of) {
  const std::set<FurnitureClass> want(classes.begin(), classes.end());
  const std::uint64_t cap = budget_bytes / 50;
  struct Candidate {
    std::uint64_t key;    // hashed (seed, index): a seeded order, the same everywhere
    int index;
    std::uint64_t bytes;  // stored_bytes
    bool operator<(const Candidate& o) const { return key != o.key ? key < o.key : index < o.index; }
  };
  std::vector<Candidate> order;
  for (std::size_t i = 0; i < lib.items().size(); ++i) {
    if (!want.count(lib.items()[i].cls)) continue;
    const std::uint64_t b = bytes_of ? bytes_of(static_cast<int>(i)) : lib.stored_bytes(static_cast<int>(i));
    if (b == 0 || b > cap) continue;
    order.push_back({splitmix64(seed ^ (0x9E3779B97F4A7C15ull * (i + 1))), static_cast<int>(i), b});
  }
  std::sort(order.begin(), order.end());
  std::vector<int> chosen;
  std::set<std::size_t> archives;
  std::uint64_t used = 0;
  auto take = [&](const Candidate& c) {
    const std::size_t archive = lib.items()[static_cast<std::size_t>(c.index)].archive;
    const std::uint64_t more = c.bytes + (archives.count(archive) ? 0 : lib.catalogue_bytes(archive));
    if (used + more > budget_bytes) return false;
    used += more;
    archives.insert(archive);
    chosen.push_back(c.index);
    return true;
  };
  std::map<FurnitureClass, int> per_class;
  std::vector<bool> taken(order.size(), false);
  for (std::size_t k = 0; k < order.size(); ++k) {
    int& n = per_class[lib.items()[static_cast<std::size_t>(order[k].index)].cls];
    if (n < 2 && take(order[k])) {
      ++n;
      taken[k] = true;
    }
  }
  for (std::size_t k = 0; k < order.size(); ++k)
    if (!taken[k]) take(order[k]);
  std::sort(chosen.begin(), chosen.end());
  return chosen;
}

}  // namespace igasa::synth
