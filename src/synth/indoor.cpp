// Furnished rooms: shell with door and window openings, furniture laid out by room-type recipes (against walls,
// around tables, in kitchen runs, on walls), then clutter on top surfaces and on the floor.

#include <array>
#include <cmath>
#include <functional>
#include <string>

#include "igasa/synth/scene.hpp"
#include "scene_common.hpp"

namespace igasa::synth {

const char* to_string(RoomType t) {
  switch (t) {
    case RoomType::Kitchen: return "kitchen";
    case RoomType::Bathroom: return "bathroom";
    case RoomType::Office: return "office";
    case RoomType::Bedroom: return "bedroom";
    case RoomType::Living: return "living";
  }
  return "room";
}

namespace {

using detail::boxes_overlap;
using detail::footprint_box;
using detail::kPi;
using C = FurnitureClass;

/// Something to place: a catalogue item or a primitive, with its size in the model frame.
struct Prop {
  C cls = C::Excluded;
  int item = -1;       // library index, -1 = primitive
  float w = 0.5f, d = 0.5f, h = 0.5f;  // m
  float elevation = 0.f;               // base above the floor (m)
  float top = -1.f;                    // top surface above the base (m), < 0 = none
  float scale = 1.f;                   // uniform scale applied to a catalogue mesh
};

struct Placed {
  Prop prop;
  Eigen::Vector2f c = Eigen::Vector2f::Zero();
  float yaw = 0.f;
  float z0 = 0.f;
  Eigen::AlignedBox3f box;
  bool clutter = false;
};

struct Wall {
  Eigen::Vector2f a, b, t, n;  // endpoints (counter-clockwise), unit tangent a->b, inward normal
  float len = 0.f;
  std::vector<Opening> openings;  // u measured from a along t (converted for the panel)
};

struct Range {
  float lo, hi;
};

/// Size ranges of primitive stand-ins (w, d, h in m), used when no mesh exists or in box rooms.
void primitive_size(C c, Rng& rng, Prop& p) {
  auto r = [&](float a, float b) { return static_cast<float>(rng.uniform(a, b)); };
  switch (c) {
    case C::Bed: p.w = r(0.9f, 1.8f); p.d = r(1.95f, 2.15f); p.h = r(0.45f, 0.6f); break;
    case C::Sofa: p.w = r(1.5f, 2.4f); p.d = r(0.8f, 1.0f); p.h = r(0.75f, 0.95f); break;
    case C::Chair: p.w = r(0.42f, 0.55f); p.d = r(0.45f, 0.55f); p.h = r(0.8f, 1.0f); break;
    case C::Table: p.w = r(0.8f, 1.8f); p.d = r(0.7f, 1.0f); p.h = r(0.45f, 0.78f); break;
    case C::Desk: p.w = r(1.1f, 1.8f); p.d = r(0.6f, 0.8f); p.h = r(0.72f, 0.76f); break;
    case C::Nightstand: p.w = r(0.4f, 0.55f); p.d = r(0.35f, 0.45f); p.h = r(0.45f, 0.6f); break;
    case C::Cabinet: p.w = r(0.8f, 2.0f); p.d = r(0.4f, 0.6f); p.h = r(0.8f, 2.1f); break;
    case C::Shelf: p.w = r(0.6f, 1.2f); p.d = r(0.28f, 0.4f); p.h = r(1.2f, 2.0f); break;
    case C::KitchenLower: p.w = 0.2f * static_cast<float>(rng.uniform_int(2, 5)); p.d = 0.6f; p.h = 0.88f; break;
    case C::KitchenUpper: p.w = 0.2f * static_cast<float>(rng.uniform_int(2, 5)); p.d = 0.35f; p.h = 0.7f; p.elevation = 1.45f; break;
    case C::Appliance: p.w = 0.6f; p.d = 0.6f; p.h = rng.chance(0.5) ? 0.85f : r(1.6f, 1.85f); break;
    case C::Toilet: p.w = 0.38f; p.d = 0.65f; p.h = 0.75f; break;
    case C::Washbasin: p.w = r(0.5f, 0.8f); p.d = r(0.4f, 0.5f); p.h = r(0.8f, 0.9f); break;
    case C::Bath: p.w = r(1.5f, 1.8f); p.d = r(0.7f, 0.8f); p.h = r(0.5f, 0.6f); break;
    case C::WallItem: p.w = r(0.4f, 1.0f); p.d = r(0.05f, 0.15f); p.h = r(0.3f, 0.8f); p.elevation = r(0.2f, 1.4f); break;
    case C::FloorLamp: p.w = p.d = r(0.25f, 0.4f); p.h = r(1.4f, 1.8f); break;
    case C::CeilingLamp: p.w = p.d = r(0.25f, 0.5f); p.h = r(0.3f, 0.6f); break;
    case C::Plant: p.w = p.d = r(0.35f, 0.6f); p.h = r(0.6f, 1.5f); break;
    case C::Clutter: p.w = r(0.06f, 0.35f); p.d = r(0.06f, 0.35f); p.h = r(0.04f, 0.35f); break;
    case C::FloorClutter: p.w = r(0.3f, 0.7f); p.d = r(0.3f, 0.6f); p.h = r(0.2f, 0.8f); break;
    default: p.w = r(1.f, 2.f); p.d = r(0.6f, 1.2f); p.h = r(0.8f, 1.4f); break;
  }
}

/// Primitive geometry in the model frame (footprint centred, base at z = 0, front towards -y).
void primitive_mesh(const Prop& p, Rng& rng, TriMesh& m) {
  const float w = p.w, d = p.d, h = p.h;
  auto box = [&](float x0, float y0, float z0, float x1, float y1, float z1) {
    add_box(m, Eigen::Vector3f(x0, y0, z0), Eigen::Vector3f(x1, y1, z1), Surface::Matte, z0 > 0.f);
  };
  auto legs = [&](float top, float s) {
    const float x = 0.5f * w - s - 0.03f, y = 0.5f * d - s - 0.03f;
    for (int i = 0; i < 4; ++i) {
      const float sx = (i & 1) ? x : -x, sy = (i & 2) ? y : -y;
      box(sx - 0.5f * s, sy - 0.5f * s, 0.f, sx + 0.5f * s, sy + 0.5f * s, top);
    }
  };
  switch (p.cls) {
    case C::Table:
    case C::Desk: {
      const float t = 0.035f;
      box(-0.5f * w, -0.5f * d, h - t, 0.5f * w, 0.5f * d, h);
      legs(h - t, 0.05f);
      break;
    }
    case C::Chair: {
      const float seat = std::min(0.47f, 0.5f * h);
      box(-0.5f * w, -0.5f * d, seat - 0.04f, 0.5f * w, 0.5f * d, seat);
      box(-0.5f * w, 0.5f * d - 0.05f, seat, 0.5f * w, 0.5f * d, h);
      legs(seat - 0.04f, 0.04f);
      break;
    }
    case C::Bed: {
      box(-0.5f * w, -0.5f * d, 0.f, 0.5f * w, 0.5f * d, 0.3f);
      box(-0.5f * w + 0.03f, -0.5f * d + 0.03f, 0.3f, 0.5f * w - 0.03f, 0.5f * d - 0.05f, h);
      box(-0.5f * w, 0.5f * d - 0.05f, 0.f, 0.5f * w, 0.5f * d, h + 0.45f);
      break;
    }
    case C::Sofa: {
      box(-0.5f * w, -0.5f * d, 0.f, 0.5f * w, 0.5f * d, 0.45f);
      box(-0.5f * w, 0.5f * d - 0.22f, 0.45f, 0.5f * w, 0.5f * d, h);
      box(-0.5f * w, -0.5f * d, 0.45f, -0.5f * w + 0.16f, 0.5f * d - 0.22f, 0.65f);
      box(0.5f * w - 0.16f, -0.5f * d, 0.45f, 0.5f * w, 0.5f * d - 0.22f, 0.65f);
      break;
    }
    case C::Shelf: {
      const float t = 0.02f;
      box(-0.5f * w, 0.5f * d - t, 0.f, 0.5f * w, 0.5f * d, h);
      box(-0.5f * w, -0.5f * d, 0.f, -0.5f * w + t, 0.5f * d, h);
      box(0.5f * w - t, -0.5f * d, 0.f, 0.5f * w, 0.5f * d, h);
      for (float z = 0.f; z < h; z += 0.36f) box(-0.5f * w + t, -0.5f * d, z, 0.5f * w - t, 0.5f * d - t, z + t);
      box(-0.5f * w, -0.5f * d, h - t, 0.5f * w, 0.5f * d, h);
      break;
    }
    case C::Toilet: {
      box(-0.5f * w, 0.5f * d - 0.2f, 0.f, 0.5f * w, 0.5f * d, h);
      add_cylinder(m, Eigen::Vector3f(0.f, -0.05f, 0.f), 0.18f, 0.42f, 16);
      break;
    }
    case C::Bath: {
      const float t = 0.06f;
      box(-0.5f * w, -0.5f * d, 0.f, 0.5f * w, 0.5f * d, 0.15f);
      box(-0.5f * w, -0.5f * d, 0.15f, 0.5f * w, -0.5f * d + t, h);
      box(-0.5f * w, 0.5f * d - t, 0.15f, 0.5f * w, 0.5f * d, h);
      box(-0.5f * w, -0.5f * d + t, 0.15f, -0.5f * w + t, 0.5f * d - t, h);
      box(0.5f * w - t, -0.5f * d + t, 0.15f, 0.5f * w, 0.5f * d - t, h);
      break;
    }
    case C::Plant: {
      add_cone(m, Eigen::Vector3f::Zero(), 0.22f * w, 0.3f * w, 0.3f * h, 12);
      add_ellipsoid(m, Eigen::Vector3f(0.f, 0.f, 0.65f * h), Eigen::Vector3f(0.5f * w, 0.5f * d, 0.35f * h), 6, 10);
      break;
    }
    case C::FloorLamp: {
      add_cylinder(m, Eigen::Vector3f::Zero(), 0.15f * w, 0.03f, 12);
      add_cylinder(m, Eigen::Vector3f::Zero(), 0.015f, h - 0.25f, 6);
      add_cone(m, Eigen::Vector3f(0.f, 0.f, h - 0.3f), 0.5f * w, 0.3f * w, 0.3f, 14);
      break;
    }
    case C::CeilingLamp: {
      add_cylinder(m, Eigen::Vector3f(0.f, 0.f, 0.2f * h), 0.01f, 0.8f * h, 6);
      add_cone(m, Eigen::Vector3f::Zero(), 0.5f * w, 0.15f * w, 0.25f * h, 14);
      break;
    }
    case C::Clutter:
    case C::FloorClutter: {
      if (rng.chance(0.4)) add_cylinder(m, Eigen::Vector3f::Zero(), 0.5f * std::min(w, d), h, 12);
      else box(-0.5f * w, -0.5f * d, 0.f, 0.5f * w, 0.5f * d, h);
      break;
    }
    default:
      box(-0.5f * w, -0.5f * d, 0.f, 0.5f * w, 0.5f * d, h);
      if (p.cls == C::Cabinet || p.cls == C::KitchenLower || p.cls == C::KitchenUpper) {
        // Door gaps and handles break the front plane a little, like real units.
        const int n = std::max(1, static_cast<int>(w / 0.45f));
        for (int i = 0; i < n; ++i) {
          const float x = -0.5f * w + (i + 0.5f) * w / n;
          box(x - 0.01f, -0.5f * d - 0.025f, 0.55f * h, x + 0.01f, -0.5f * d, 0.55f * h + 0.12f);
        }
      }
      break;
  }
}

class RoomBuilder {
 public:
  RoomBuilder(Rng& rng, const FurnitureLibrary* lib, Scene& scene) : rng_(rng), lib_(lib), scene_(scene) {}

  void build(const IndoorOptions& opt);

 private:
  Rng& rng_;
  const FurnitureLibrary* lib_;
  Scene& scene_;
  RoomType type_ = RoomType::Living;
  float lx_ = 4.f, ly_ = 4.f, hc_ = 2.6f;
  bool meshes_ = false;
  double density_ = 1.0;
  std::array<Wall, 4> walls_;
  std::vector<Placed> placed_;
  std::vector<Eigen::AlignedBox3f> keepout_;
  std::vector<Eigen::AlignedBox3f> details_;  // architectural detail boxes (also in keepout_)
  TriMesh prim_;  // shell + primitive items, one BVH

  float rf(float a, float b) { return static_cast<float>(rng_.uniform(a, b)); }
  int count(int lo, int hi) {
    const int n = rng_.uniform_int(lo, hi);
    return density_ == 1.0 ? n : static_cast<int>(std::floor(n * density_ + rng_.uniform()));
  }

  /// Draws a prop of class c (catalogue mesh when available), optionally filtered by size.
  bool sample(C c, Prop& p, const std::function<bool(const FurnitureItem&)>& ok = nullptr) {
    p = Prop();
    p.cls = c;
    if (meshes_ && lib_) {
      const auto& ids = lib_->of_class(c);
      for (int attempt = 0; attempt < 12 && !ids.empty(); ++attempt) {
        const int id = rng_.pick(ids);
        const FurnitureItem& it = lib_->items()[static_cast<std::size_t>(id)];
        if (ok && !ok(it)) continue;
        p.item = id;
        p.scale = rf(0.94f, 1.06f);
        p.w = it.width * p.scale;
        p.d = it.depth * p.scale;
        p.h = it.height * p.scale;
        p.elevation = it.elevation;
        p.top = it.drop_on_top >= 0.f ? it.drop_on_top * p.scale : -1.f;
        return true;
      }
    }
    primitive_size(c, rng_, p);
    FurnitureItem fake;
    fake.width = p.w;
    fake.depth = p.d;
    fake.height = p.h;
    fake.elevation = p.elevation;
    if (ok && !ok(fake)) return false;
    return true;
  }

  static float top_of(const Prop& p) {
    if (p.top >= 0.05f * p.h && p.top <= p.h * 1.01f) return p.top;
    switch (p.cls) {
      case C::Table: case C::Desk: case C::Nightstand: case C::Cabinet: case C::KitchenLower:
      case C::Appliance: case C::Shelf: case C::Washbasin:
        return p.h;
      default:
        return -1.f;
    }
  }

  /// True when @p b is inside the room and clear of every placed item but @p ignore (an index) and of door zones.
  bool free(const Eigen::AlignedBox3f& b, int ignore = -1, bool check_keepout = true) const {
    if (b.min().x() < -1e-3f || b.min().y() < -1e-3f || b.max().x() > lx_ + 1e-3f || b.max().y() > ly_ + 1e-3f ||
        b.max().z() > hc_)
      return false;
    for (std::size_t i = 0; i < placed_.size(); ++i)
      if (static_cast<int>(i) != ignore && boxes_overlap(b, placed_[i].box, 0.005f)) return false;
    if (check_keepout)
      for (const auto& k : keepout_)
        if (boxes_overlap(b, k)) return false;
    return true;
  }

  /// True when @p b clears every architectural detail (for placements that skip the door zones).
  bool clear_of_details(const Eigen::AlignedBox3f& b) const {
    for (const auto& d : details_)
      if (boxes_overlap(b, d)) return false;
    return true;
  }

  /// True when an item spanning [s0, s1] along wall k and [z0, z1] in height clears its openings.
  bool clears_openings(int k, float s0, float s1, float z0, float z1) const {
    for (const auto& o : walls_[static_cast<std::size_t>(k)].openings)
      if (s1 > o.u0 - 0.05f && s0 < o.u1 + 0.05f && z1 > o.v0 - 0.03f && z0 < o.v1 + 0.03f) return false;
    return true;
  }

  /// Records a placement; returns its index (indices stay valid, pointers would not).
  int commit(const Prop& p, const Eigen::Vector2f& c, float yaw, float z0, bool clutter = false) {
    Placed q;
    q.prop = p;
    q.c = c;
    q.yaw = yaw;
    q.z0 = z0;
    q.box = footprint_box(c, yaw, p.w, p.d, z0, p.h);
    q.clutter = clutter;
    placed_.push_back(q);
    return static_cast<int>(placed_.size()) - 1;
  }

  /// A wall drawn with probability proportional to its length.
  int random_wall() {
    std::vector<double> wl;
    for (const auto& w : walls_) wl.push_back(w.len);
    return static_cast<int>(rng_.pick_weighted(wl));
  }

  /// Against wall k (or a random wall when k < 0), back to the wall, at @p s (random when < 0).
  int place_wall(const Prop& p, int k = -1, float s = -1.f, float gap = 0.01f) {
    for (int attempt = 0; attempt < 30; ++attempt) {
      const int wk = k < 0 ? random_wall() : k;
      const Wall& w = walls_[static_cast<std::size_t>(wk)];
      if (w.len < p.w + 0.02f) {
        if (k >= 0) return -1;
        continue;
      }
      const float ss = s >= 0.f ? s : rf(0.5f * p.w + 0.01f, w.len - 0.5f * p.w - 0.01f);
      const Eigen::Vector2f c = w.a + ss * w.t + (0.5f * p.d + gap) * w.n;
      const float yaw = std::atan2(w.n.x(), -w.n.y());  // model front (-y) faces into the room
      const float z0 = p.elevation;
      if (!clears_openings(wk, ss - 0.5f * p.w, ss + 0.5f * p.w, z0, z0 + p.h)) {
        if (s >= 0.f) return -1;
        continue;
      }
      if (free(footprint_box(c, yaw, p.w, p.d, z0, p.h))) return commit(p, c, yaw, z0);
      if (s >= 0.f) return -1;
    }
    return -1;
  }

  /// Anywhere on the floor with an axis-aligned yaw (plus jitter), at least @p margin from the walls.
  int place_free(const Prop& p, float margin = 0.3f, float jitter_deg = 6.f) {
    for (int attempt = 0; attempt < 30; ++attempt) {
      const float yaw = 0.5f * kPi * static_cast<float>(rng_.uniform_int(0, 3)) + rf(-jitter_deg, jitter_deg) * kPi / 180.f;
      const float r = 0.5f * std::max(p.w, p.d);
      if (lx_ < 2 * (margin + r) || ly_ < 2 * (margin + r)) return -1;
      const Eigen::Vector2f c(rf(margin + r, lx_ - margin - r), rf(margin + r, ly_ - margin - r));
      if (free(footprint_box(c, yaw, p.w, p.d, p.elevation, p.h))) return commit(p, c, yaw, p.elevation);
    }
    return -1;
  }

  /// Chairs around a table (each on a random side, facing it, allowed to tuck under it).
  void chairs_around(int table_index, int n) {
    const Placed table = placed_[static_cast<std::size_t>(table_index)];
    for (int i = 0; i < n; ++i) {
      Prop ch;
      if (!sample(C::Chair, ch, [](const FurnitureItem& it) { return it.width < 0.75f && it.height < 1.25f; })) continue;
      for (int attempt = 0; attempt < 8; ++attempt) {
        const int side = rng_.uniform_int(0, 3);
        const float tw = table.prop.w, td = table.prop.d;
        Eigen::Vector2f local, out_n;
        if (side < 2) {
          out_n = Eigen::Vector2f(0.f, side == 0 ? -1.f : 1.f);
          local = Eigen::Vector2f(rf(-0.35f, 0.35f) * tw, out_n.y() * (0.5f * td + 0.18f * ch.d));
        } else {
          out_n = Eigen::Vector2f(side == 2 ? -1.f : 1.f, 0.f);
          local = Eigen::Vector2f(out_n.x() * (0.5f * tw + 0.18f * ch.d), rf(-0.3f, 0.3f) * td);
        }
        const Eigen::Matrix2f R = Eigen::Rotation2Df(table.yaw).toRotationMatrix();
        const Eigen::Vector2f c = table.c + R * local;
        const Eigen::Vector2f face = -(R * out_n);  // chair front points at the table
        const float yaw = std::atan2(face.x(), -face.y()) + rf(-0.25f, 0.25f);
        Eigen::AlignedBox3f b = footprint_box(c, yaw, ch.w, ch.d, 0.f, ch.h);
        Eigen::AlignedBox3f test = b;
        // The part under the table top is allowed: test only the outer half of the chair against everything.
        test.min() += Eigen::Vector3f(0.1f, 0.1f, 0.f) * std::min(ch.w, ch.d);
        test.max() -= Eigen::Vector3f(0.1f, 0.1f, 0.f) * std::min(ch.w, ch.d);
        if (free(test, table_index)) {
          commit(ch, c, yaw, 0.f);
          break;
        }
      }
    }
  }

  /// Clutter on top surfaces of placed furniture, and some on the floor.
  void clutter(int on_surfaces, int on_floor) {
    std::vector<int> surfaces;
    std::vector<double> area;
    for (std::size_t i = 0; i < placed_.size(); ++i) {
      const auto& q = placed_[i];
      const float top = top_of(q.prop);
      if (q.clutter || top < 0.f || q.z0 + top > 1.9f) continue;
      surfaces.push_back(static_cast<int>(i));
      area.push_back(q.prop.w * q.prop.d);
    }
    for (int i = 0; i < on_surfaces && !surfaces.empty(); ++i) {
      const std::size_t si = static_cast<std::size_t>(surfaces[rng_.pick_weighted(area)]);
      Prop p;
      if (!sample(C::Clutter, p)) continue;
      const Placed s = placed_[si];  // copy: commit() may reallocate placed_
      if (p.w > 0.9f * s.prop.w || p.d > 0.9f * s.prop.d) continue;
      for (int attempt = 0; attempt < 6; ++attempt) {
        const Eigen::Matrix2f R = Eigen::Rotation2Df(s.yaw).toRotationMatrix();
        const float mx = 0.5f * (s.prop.w - std::max(p.w, p.d)), my = 0.5f * (s.prop.d - std::max(p.w, p.d));
        if (mx < 0.f || my < 0.f) break;
        const Eigen::Vector2f c = s.c + R * Eigen::Vector2f(rf(-mx, mx), rf(-my, my));
        const float yaw = rf(-kPi, kPi);
        const float z0 = s.z0 + top_of(s.prop);
        const Eigen::AlignedBox3f b = footprint_box(c, yaw, p.w, p.d, z0, p.h);
        if (free(b, static_cast<int>(si), false) && clear_of_details(b)) {
          commit(p, c, yaw, z0, true);
          break;
        }
      }
    }
    for (int i = 0; i < on_floor; ++i) {
      Prop p;
      const C c = rng_.chance(0.7) ? C::FloorClutter : C::Clutter;
      if (!sample(c, p, [](const FurnitureItem& it) { return it.elevation < 0.05f; })) continue;
      p.elevation = 0.f;
      const int q = rng_.chance(0.5) ? place_wall(p, -1, -1.f, rf(0.01f, 0.2f)) : place_free(p, 0.2f, 180.f);
      if (q >= 0) placed_[static_cast<std::size_t>(q)].clutter = true;
    }
  }

  void recipe();
  void kitchen_run();
  void wall_details(double amount);
  /// Box spanning [s0, s1] along wall k, [o0, o1] inward from it and [z0, z1] in height, in room coordinates.
  Eigen::AlignedBox3f wall_box(int k, float s0, float s1, float o0, float o1, float z0, float z1) const {
    const Wall& w = walls_[static_cast<std::size_t>(k)];
    const Eigen::Vector2f p = w.a + s0 * w.t + o0 * w.n, q = w.a + s1 * w.t + o1 * w.n;
    return Eigen::AlignedBox3f(Eigen::Vector3f(std::min(p.x(), q.x()), std::min(p.y(), q.y()), z0),
                               Eigen::Vector3f(std::max(p.x(), q.x()), std::max(p.y(), q.y()), z1));
  }
  void make_shell(TriMesh& m, bool ceiling, float thickness);
  void emit();
};

void RoomBuilder::kitchen_run() {
  // Longest wall first; lower units side by side from one corner, upper units above where no window is.
  int k = 0;
  for (int i = 1; i < 4; ++i)
    if (walls_[static_cast<std::size_t>(i)].len > walls_[static_cast<std::size_t>(k)].len) k = i;
  const int runs = rng_.chance(0.5) ? 2 : 1;
  for (int r = 0; r < runs; ++r) {
    const int wk = (k + r) % 4;
    const Wall& w = walls_[static_cast<std::size_t>(wk)];
    float s = r == 0 ? 0.01f : 0.65f;  // the second run starts after the corner unit of the first
    bool fridge = r == 0 && rng_.chance(0.8);
    while (s < w.len - 0.3f) {
      Prop p;
      bool ok;
      if (fridge) {
        ok = sample(C::Appliance, p, [](const FurnitureItem& it) { return it.height > 1.4f && it.width < 1.f; });
        fridge = false;
      } else if (rng_.chance(0.2)) {
        ok = sample(C::Appliance, p, [](const FurnitureItem& it) { return it.height < 1.f && it.height > 0.7f && it.width < 0.8f; });
      } else {
        ok = sample(C::KitchenLower, p, [](const FurnitureItem& it) { return it.height < 1.3f && it.width < 1.3f; });
      }
      if (!ok || s + p.w > w.len - 0.01f) {
        s += 0.2f;
        continue;
      }
      p.elevation = 0.f;
      const int q = place_wall(p, wk, s + 0.5f * p.w, 0.01f);
      if (q < 0) {
        s += 0.2f;
        continue;
      }
      const Placed lower = placed_[static_cast<std::size_t>(q)];
      s += p.w + 0.005f;
      if (lower.prop.h < 1.2f && rng_.chance(0.75)) {
        Prop u;
        if (sample(C::KitchenUpper, u, [&](const FurnitureItem& it) { return it.width <= lower.prop.w + 0.05f && it.depth < 0.5f; })) {
          if (!(u.elevation > 1.2f && u.elevation < 1.8f)) u.elevation = rf(1.4f, 1.55f);
          const float su = (s - p.w - 0.005f) + 0.5f * lower.prop.w;
          place_wall(u, wk, su, 0.01f);
        }
      }
    }
  }
}

void RoomBuilder::recipe() {
  Prop p;
  auto wall_item = [&](C c, int n) {
    for (int i = 0; i < n; ++i)
      if (sample(c, p)) place_wall(p);
  };
  auto free_item = [&](C c, int n) {
    for (int i = 0; i < n; ++i)
      if (sample(c, p)) place_free(p);
  };
  switch (type_) {
    case RoomType::Kitchen: {
      kitchen_run();
      if (count(0, 1) && sample(C::Table, p, [](const FurnitureItem& it) { return it.height > 0.6f && it.width < 1.8f; })) {
        const int t = place_free(p, 0.4f);
        if (t >= 0) chairs_around(t, count(2, 4));
      }
      wall_item(C::WallItem, count(0, 1));
      free_item(C::Plant, count(0, 1));
      clutter(count(10, 18), count(1, 3));
      break;
    }
    case RoomType::Bathroom: {
      wall_item(C::Toilet, 1);
      wall_item(C::Washbasin, count(1, 2));
      wall_item(C::Bath, 1);
      wall_item(C::WallItem, count(1, 3));
      wall_item(C::Cabinet, count(0, 1));
      clutter(count(5, 10), count(1, 3));
      break;
    }
    case RoomType::Office: {
      const int desks = count(1, 4);
      for (int i = 0; i < desks; ++i) {
        if (!sample(C::Desk, p, [](const FurnitureItem& it) { return it.height < 1.2f; })) continue;
        const int d = rng_.chance(0.6) ? place_wall(p) : place_free(p, 0.5f);
        if (d < 0) continue;
        const Placed desk = placed_[static_cast<std::size_t>(d)];
        Prop ch;
        if (sample(C::Chair, ch, [](const FurnitureItem& it) { return it.width < 0.8f && it.height < 1.3f; })) {
          const Eigen::Matrix2f R = Eigen::Rotation2Df(desk.yaw).toRotationMatrix();
          const Eigen::Vector2f c = desk.c + R * Eigen::Vector2f(rf(-0.2f, 0.2f) * desk.prop.w, -(0.5f * desk.prop.d + 0.25f * ch.d));
          const float yaw = desk.yaw + kPi + rf(-0.5f, 0.5f);
          if (free(footprint_box(c, yaw, ch.w * 0.8f, ch.d * 0.8f, 0.f, ch.h), d)) commit(ch, c, yaw, 0.f);
        }
      }
      wall_item(C::Shelf, count(1, 3));
      wall_item(C::Cabinet, count(1, 2));
      free_item(C::Plant, count(0, 2));
      wall_item(C::WallItem, count(0, 2));
      if (count(0, 1)) {
        if (sample(C::Table, p, [](const FurnitureItem& it) { return it.height > 0.6f; })) {
          const int t = place_free(p, 0.5f);
          if (t >= 0) chairs_around(t, count(2, 4));
        }
      }
      clutter(count(10, 18), count(2, 5));
      break;
    }
    case RoomType::Bedroom: {
      if (sample(C::Bed, p)) {
        const int b = place_wall(p);
        if (b >= 0) {
          const Placed bed = placed_[static_cast<std::size_t>(b)];
          const int ns = count(1, 2);
          for (int i = 0; i < ns; ++i) {
            Prop n;
            if (!sample(C::Nightstand, n)) continue;
            const float side = i == 0 ? 1.f : -1.f;
            const Eigen::Matrix2f R = Eigen::Rotation2Df(bed.yaw).toRotationMatrix();
            const Eigen::Vector2f c = bed.c + R * Eigen::Vector2f(side * (0.5f * bed.prop.w + 0.5f * n.w + 0.04f),
                                                                  0.5f * bed.prop.d - 0.5f * n.d - 0.01f);
            if (free(footprint_box(c, bed.yaw, n.w, n.d, 0.f, n.h))) commit(n, c, bed.yaw, 0.f);
          }
        }
      }
      wall_item(C::Cabinet, count(1, 3));
      wall_item(C::Shelf, count(0, 1));
      if (count(0, 1) && sample(C::Desk, p, [](const FurnitureItem& it) { return it.height < 1.2f; })) place_wall(p);
      free_item(C::Chair, count(0, 1));
      free_item(C::Plant, count(0, 1));
      wall_item(C::WallItem, count(0, 2));
      clutter(count(8, 14), count(2, 5));
      break;
    }
    case RoomType::Living: {
      const int sofa = sample(C::Sofa, p) ? place_wall(p) : -1;
      if (sofa >= 0) {
        const Placed s = placed_[static_cast<std::size_t>(sofa)];
        Prop t;
        if (sample(C::Table, t, [](const FurnitureItem& it) { return it.height < 0.6f; })) {
          const Eigen::Matrix2f R = Eigen::Rotation2Df(s.yaw).toRotationMatrix();
          const Eigen::Vector2f c = s.c + R * Eigen::Vector2f(0.f, -(0.5f * s.prop.d + 0.45f + 0.5f * t.d));
          if (free(footprint_box(c, s.yaw, t.w, t.d, 0.f, t.h))) commit(t, c, s.yaw, 0.f);
        }
      }
      if (count(0, 1) && sample(C::Sofa, p)) place_wall(p);
      free_item(C::Chair, count(0, 2));
      if (sample(C::Cabinet, p, [](const FurnitureItem& it) { return it.height < 1.2f; })) place_wall(p);  // TV unit
      wall_item(C::Shelf, count(1, 2));
      if (count(0, 1) && sample(C::Table, p, [](const FurnitureItem& it) { return it.height > 0.6f; })) {
        const int t = place_free(p, 0.5f);
        if (t >= 0) chairs_around(t, count(2, 4));
      }
      free_item(C::Plant, count(1, 3));
      free_item(C::FloorLamp, count(0, 2));
      wall_item(C::WallItem, count(0, 2));
      if (count(0, 1) && sample(C::Large, p, [](const FurnitureItem& it) { return it.height < 2.2f; })) place_wall(p);
      clutter(count(10, 18), count(2, 4));
      break;
    }
  }
  if (scene_.ceiling && count(0, 1) && sample(C::CeilingLamp, p, [&](const FurnitureItem& it) { return it.height < 0.8f; })) {
    p.elevation = hc_ - p.h - 0.005f;
    const Eigen::Vector2f c(0.5f * lx_ + rf(-0.3f, 0.3f), 0.5f * ly_ + rf(-0.3f, 0.3f));
    const Eigen::AlignedBox3f b = footprint_box(c, 0.f, p.w, p.d, p.elevation, p.h);
    if (free(b, -1, false) && clear_of_details(b)) commit(p, c, 0.f, p.elevation);  // a beam, not a door zone
  }
}

void RoomBuilder::make_shell(TriMesh& m, bool ceiling, float thickness) {
  const float out = 2.0f;  // a corridor-like outer shell, seen only through the doors
  add_quad(m, Eigen::Vector3f(-out, -out, 0.f), Eigen::Vector3f(lx_ + out, -out, 0.f),
           Eigen::Vector3f(lx_ + out, ly_ + out, 0.f), Eigen::Vector3f(-out, ly_ + out, 0.f));
  if (ceiling)
    add_quad(m, Eigen::Vector3f(-out, -out, hc_), Eigen::Vector3f(lx_ + out, -out, hc_),
             Eigen::Vector3f(lx_ + out, ly_ + out, hc_), Eigen::Vector3f(-out, ly_ + out, hc_));
  const Eigen::Vector3f lo(-out, -out, 0.f), hi(lx_ + out, ly_ + out, hc_);
  add_quad(m, Eigen::Vector3f(lo.x(), lo.y(), 0), Eigen::Vector3f(hi.x(), lo.y(), 0), Eigen::Vector3f(hi.x(), lo.y(), hc_),
           Eigen::Vector3f(lo.x(), lo.y(), hc_));
  add_quad(m, Eigen::Vector3f(lo.x(), hi.y(), 0), Eigen::Vector3f(hi.x(), hi.y(), 0), Eigen::Vector3f(hi.x(), hi.y(), hc_),
           Eigen::Vector3f(lo.x(), hi.y(), hc_));
  add_quad(m, Eigen::Vector3f(lo.x(), lo.y(), 0), Eigen::Vector3f(lo.x(), hi.y(), 0), Eigen::Vector3f(lo.x(), hi.y(), hc_),
           Eigen::Vector3f(lo.x(), lo.y(), hc_));
  add_quad(m, Eigen::Vector3f(hi.x(), lo.y(), 0), Eigen::Vector3f(hi.x(), hi.y(), 0), Eigen::Vector3f(hi.x(), hi.y(), hc_),
           Eigen::Vector3f(hi.x(), lo.y(), hc_));
  for (const auto& w : walls_) {
    // The panel runs from b back to a so that (u x z) is the inward normal and reveals go into the wall.
    std::vector<Opening> ops;
    for (Opening o : w.openings) {
      const float u0 = w.len - o.u1, u1 = w.len - o.u0;
      o.u0 = u0;
      o.u1 = u1;
      o.depth = thickness;
      ops.push_back(o);
    }
    const Eigen::Vector3f origin(w.b.x(), w.b.y(), 0.f);
    const Eigen::Vector3f u(-w.t.x(), -w.t.y(), 0.f);
    add_panel(m, origin, u, Eigen::Vector3f::UnitZ(), w.len, hc_, ops);
    // Skirting board: a small step at the wall foot that real rooms have.
    if (rng_.chance(0.5)) {
      const float sh = rf(0.05f, 0.1f);
      std::vector<Opening> doors;
      for (const auto& o : ops)
        if (o.v0 <= 0.f) {
          Opening d = o;
          d.depth = 0.f;
          doors.push_back(d);
        }
      const Eigen::Vector3f n3(w.n.x(), w.n.y(), 0.f);
      add_panel(m, origin + 0.012f * n3, u, Eigen::Vector3f::UnitZ(), w.len, sh, doors);
      add_panel(m, origin + 0.012f * n3 + sh * Eigen::Vector3f::UnitZ(), u, -n3, w.len, 0.012f, doors);
    }
  }
}

void RoomBuilder::build(const IndoorOptions& opt) {
  type_ = static_cast<RoomType>(rng_.pick_weighted({1.0, 0.7, 1.0, 1.0, 1.2}));
  switch (type_) {
    case RoomType::Kitchen: lx_ = rf(2.6f, 4.5f); ly_ = rf(2.4f, 4.0f); break;
    case RoomType::Bathroom: lx_ = rf(1.8f, 3.2f); ly_ = rf(1.7f, 2.8f); break;
    case RoomType::Office: lx_ = rf(3.0f, 6.0f); ly_ = rf(2.8f, 5.0f); break;
    case RoomType::Bedroom: lx_ = rf(3.0f, 4.8f); ly_ = rf(2.8f, 4.2f); break;
    case RoomType::Living: lx_ = rf(3.8f, 6.5f); ly_ = rf(3.2f, 5.5f); break;
  }
  hc_ = rf(2.4f, 2.9f);
  scene_.kind = "indoor";
  scene_.type = to_string(type_);
  scene_.ceiling = rng_.chance(0.7);
  scene_.size = Eigen::Vector3d(lx_, ly_, hc_);
  scene_.surface_key = rng_.next();
  const bool have_meshes = lib_ != nullptr;
  const double mode = rng_.uniform();
  density_ = std::max(0.0, opt.density);
  if (!have_meshes) {
    scene_.mode = "primitives";
  } else if (mode < opt.boxes_probability) {
    scene_.mode = "boxes";
  } else if (mode < opt.boxes_probability + opt.sparse_probability) {
    scene_.mode = "sparse";
    density_ *= 0.5;
  } else {
    scene_.mode = "furniture";
  }
  meshes_ = have_meshes && scene_.mode != "boxes";

  const std::array<Eigen::Vector2f, 4> corner{Eigen::Vector2f(0, 0), Eigen::Vector2f(lx_, 0), Eigen::Vector2f(lx_, ly_),
                                              Eigen::Vector2f(0, ly_)};
  for (int k = 0; k < 4; ++k) {
    Wall& w = walls_[static_cast<std::size_t>(k)];
    w.a = corner[static_cast<std::size_t>(k)];
    w.b = corner[static_cast<std::size_t>((k + 1) % 4)];
    w.len = (w.b - w.a).norm();
    w.t = (w.b - w.a) / w.len;
    w.n = Eigen::Vector2f(-w.t.y(), w.t.x());
  }
  // Doors (1-2) and windows (0-2), never overlapping on a wall.
  auto add_opening = [&](bool door) {
    for (int attempt = 0; attempt < 20; ++attempt) {
      const int k = rng_.uniform_int(0, 3);
      Wall& w = walls_[static_cast<std::size_t>(k)];
      const float width = door ? rf(0.8f, 0.95f) : rf(0.6f, 1.6f);
      if (w.len < width + 0.4f) continue;
      const float s0 = rf(0.15f, w.len - width - 0.15f);
      Opening o;
      o.u0 = s0;
      o.u1 = s0 + width;
      o.v0 = door ? 0.f : rf(0.8f, 1.0f);
      o.v1 = door ? rf(2.0f, 2.1f) : std::min(hc_ - 0.2f, o.v0 + rf(1.0f, 1.4f));
      o.closed = !door;
      o.back = Surface::Transparent;  // window glass: the depth camera sees nothing there
      bool clash = false;
      for (const auto& q : w.openings)
        if (o.u1 > q.u0 - 0.3f && o.u0 < q.u1 + 0.3f) clash = true;
      if (clash) continue;
      w.openings.push_back(o);
      if (door) {
        const Eigen::Vector2f p0 = w.a + (s0 - 0.1f) * w.t, p1 = w.a + (s0 + width + 0.1f) * w.t + 1.0f * w.n;
        keepout_.emplace_back(Eigen::Vector3f(std::min(p0.x(), p1.x()), std::min(p0.y(), p1.y()), 0.f),
                              Eigen::Vector3f(std::max(p0.x(), p1.x()), std::max(p0.y(), p1.y()), 2.1f));
        ++scene_.doors;
      } else {
        ++scene_.windows;
      }
      return;
    }
  };
  const int doors = rng_.chance(0.65) ? 1 : 2;
  for (int i = 0; i < doors; ++i) add_opening(true);
  const int windows = type_ == RoomType::Bathroom ? rng_.uniform_int(0, 1) : rng_.uniform_int(0, 2);
  for (int i = 0; i < windows; ++i) add_opening(false);

  if (opt.wall_detail > 0.0) wall_details(opt.wall_detail);  // before the furniture, which must clear them
  recipe();
  make_shell(prim_, scene_.ceiling, rf(0.1f, 0.2f));
  emit();
}

void RoomBuilder::wall_details(double amount) {
  // Counts scale with `amount` like count() scales with the density (an expected value, not a cap).
  auto n_of = [&](double mean) { return static_cast<int>(std::floor(mean * amount + rng_.uniform())); };
  auto clear = [&](const Eigen::AlignedBox3f& b) {
    for (const auto& k : keepout_)
      if (boxes_overlap(b, k, 0.02f)) return false;
    return true;
  };
  auto add = [&](const Eigen::AlignedBox3f& b) {
    add_box(prim_, b.min(), b.max(), Surface::Matte, b.min().z() > 0.f);
    keepout_.push_back(b);
    details_.push_back(b);
    ++scene_.details;
  };
  // Chimney breasts and pillars: floor to ceiling, they split a wall into several planes.
  for (int i = n_of(0.8); i > 0; --i)
    for (int attempt = 0; attempt < 10; ++attempt) {
      const int k = random_wall();
      const float len = walls_[static_cast<std::size_t>(k)].len;
      const float w = rf(0.3f, std::min(1.8f, 0.5f * len)), d = rf(0.1f, 0.6f);
      const float s0 = rf(0.f, len - w);
      if (!clears_openings(k, s0, s0 + w, 0.f, hc_)) continue;
      const Eigen::AlignedBox3f b = wall_box(k, s0, s0 + w, 0.f, d, 0.f, hc_);
      if (!clear(b)) continue;
      add(b);
      break;
    }
  // Under each window: a sill (most windows) and a radiator (often).
  for (int k = 0; k < 4; ++k)
    for (const auto& o : walls_[static_cast<std::size_t>(k)].openings) {
      if (o.v0 <= 0.f) continue;  // a door
      if (rng_.chance(std::min(1.0, 0.7 * amount))) {
        const Eigen::AlignedBox3f b =
            wall_box(k, o.u0 - 0.05f, o.u1 + 0.05f, 0.f, rf(0.04f, 0.25f), o.v0 - rf(0.02f, 0.04f), o.v0);
        if (clear(b)) add(b);
      }
      if (rng_.chance(std::min(1.0, 0.6 * amount))) {
        const float w = (o.u1 - o.u0) * rf(0.6f, 1.0f), s0 = 0.5f * (o.u0 + o.u1 - w), z0 = rf(0.08f, 0.2f);
        const float z1 = std::min(o.v0 - 0.08f, z0 + rf(0.4f, 0.7f));
        if (z1 > z0 + 0.2f) {
          const float g = rf(0.03f, 0.06f);
          const Eigen::AlignedBox3f b = wall_box(k, s0, s0 + w, g, g + rf(0.05f, 0.12f), z0, z1);
          if (clear(b)) add(b);
        }
      }
    }
  // Wall shelves (one to three boards above each other) and wall cabinets.
  for (int i = n_of(1.2); i > 0; --i)
    for (int attempt = 0; attempt < 10; ++attempt) {
      const int k = random_wall();
      const float len = walls_[static_cast<std::size_t>(k)].len;
      const bool cabinet = rng_.chance(0.35);
      const float w = rf(0.5f, std::min(1.5f, len - 0.2f));
      if (w < 0.3f) break;
      const float s0 = rf(0.1f, len - w - 0.1f);
      if (cabinet) {
        const float z0 = rf(1.4f, 1.8f), z1 = std::min(hc_ - 0.05f, z0 + rf(0.4f, 0.8f));
        if (z1 < z0 + 0.3f || !clears_openings(k, s0, s0 + w, z0, z1)) continue;
        const Eigen::AlignedBox3f b = wall_box(k, s0, s0 + w, 0.f, rf(0.28f, 0.4f), z0, z1);
        if (!clear(b)) continue;
        add(b);
      } else {
        const int boards = rng_.uniform_int(1, 3);
        const float z0 = rf(0.9f, 1.8f), gap = rf(0.25f, 0.4f), d = rf(0.16f, 0.3f), t = rf(0.02f, 0.04f);
        const float top = z0 + (boards - 1) * gap + t;
        if (top > hc_ - 0.1f || !clears_openings(k, s0, s0 + w, z0, top)) continue;
        const Eigen::AlignedBox3f all = wall_box(k, s0, s0 + w, 0.f, d, z0, top);
        if (!clear(all)) continue;
        for (int j = 0; j < boards; ++j) add(wall_box(k, s0, s0 + w, 0.f, d, z0 + j * gap, z0 + j * gap + t));
      }
      break;
    }
  // A ceiling beam or bulkhead across the room.
  if (scene_.ceiling && rng_.chance(std::min(1.0, 0.3 * amount))) {
    const bool along_x = rng_.chance(0.5);
    const float w = rf(0.2f, 0.5f), d = std::min(rf(0.15f, 0.4f), hc_ - 2.15f);  // above door heads (2.1 m)
    const float c = along_x ? rf(0.3f, ly_ - 0.3f - w) : rf(0.3f, lx_ - 0.3f - w);
    const Eigen::AlignedBox3f b =
        along_x ? Eigen::AlignedBox3f(Eigen::Vector3f(0.f, c, hc_ - d), Eigen::Vector3f(lx_, c + w, hc_))
                : Eigen::AlignedBox3f(Eigen::Vector3f(c, 0.f, hc_ - d), Eigen::Vector3f(c + w, ly_, hc_));
    add(b);
  }
}

void RoomBuilder::emit() {
  for (const auto& b : details_) scene_.obstacles.push_back(b);
  for (const auto& q : placed_) {
    bool done = false;
    if (q.prop.item >= 0 && lib_) {
      // Catalogue models already have the catalogue size; the prop's uniform scale jitter is applied here.
      done = detail::add_model(scene_, *lib_, q.prop.item, Eigen::Vector3f(q.c.x(), q.c.y(), q.z0), q.yaw, q.prop.scale);
    }
    if (!done) {
      TriMesh m;
      Rng local(hash_key(scene_.surface_key, static_cast<std::uint64_t>(&q - placed_.data())));
      primitive_mesh(q.prop, local, m);
      prim_.append(m, detail::place(Eigen::Vector3f(q.c.x(), q.c.y(), q.z0), q.yaw));
      ++scene_.primitives;
    }
    if (q.clutter) ++scene_.clutter;
    else ++scene_.furniture;
    scene_.obstacles.push_back(q.box);
  }
  scene_.world.add(std::make_shared<TriangleBvh>(prim_));
  scene_.world.build();
  detail::finish_models(scene_);
  scene_.interior = Eigen::AlignedBox3f(Eigen::Vector3f(0.f, 0.f, 0.f), Eigen::Vector3f(lx_, ly_, hc_));
}

}  // namespace

Scene build_indoor_scene(Rng& rng, const FurnitureLibrary* lib, const IndoorOptions& opt) {
  Scene scene;
  RoomBuilder b(rng, lib, scene);
  b.build(opt);
  return scene;
}

Scene build_object_scene(Rng& rng, const FurnitureLibrary* lib, double extent_min, double extent_max) {
  Scene scene;
  scene.kind = "object";
  scene.surface_key = rng.next();
  // Classes with a shape of their own (curved, articulated, hollow): what people scan as single objects.
  // Flat-fronted units (cabinets, kitchen runs, wall items) are mostly one plane from any side and are left out.
  static const C kClasses[] = {C::Chair, C::Sofa, C::Table, C::Plant, C::Clutter, C::FloorClutter, C::Toilet,
                               C::Washbasin, C::FloorLamp, C::Appliance, C::Large, C::Car, C::StreetFurniture,
                               C::Bush, C::Bed, C::Bath, C::Nightstand, C::Desk, C::CeilingLamp};
  // Weights as drawn; the generator's symmetry filter then rejects about half the draws (most tables, boxes, lamps
  // and bottles), so classes that always pass (toilets) are drawn less to keep the mix varied.
  static const std::vector<double> kWeights = {3.0, 2.0, 1.5, 2.0, 3.0, 1.5, 0.4, 0.7, 1.0, 0.7, 1.5, 2.0, 1.5,
                                               0.7, 0.5, 0.5, 0.5, 0.5, 0.7};
  // Largest extent drawn log-uniformly: object sizes span a decade, as between a mug and a chair.
  const double target = extent_min * std::pow(extent_max / extent_min, rng.uniform());
  const float yaw = static_cast<float>(rng.uniform(-kPi, kPi));
  std::shared_ptr<const FurnitureModel> model;
  int item = -1;
  C cls = C::Chair;
  for (int attempt = 0; attempt < 12 && !model; ++attempt) {
    cls = kClasses[rng.pick_weighted(kWeights)];
    if (!lib) break;
    const std::vector<int>& of = lib->of_class(cls);
    if (of.empty()) continue;
    item = of[static_cast<std::size_t>(rng.uniform_int(0, static_cast<int>(of.size()) - 1))];
    model = lib->model(item);
    if (model && (!model->bvh || model->bounds.isEmpty())) model.reset();
  }
  if (model) {
    const float extent = model->bounds.sizes().maxCoeff();
    const float scale = extent > 0.f ? static_cast<float>(target) / extent : 1.f;
    scene.world.add(model->bvh, detail::rot_z(yaw), Eigen::Vector3f::Zero(), scale);
    scene.models.push_back(item);
    scene.mode = "mesh";
    scene.type = to_string(cls);
  } else {
    // No catalogue (or nothing loadable): a primitive stand-in of the class, scaled the same way.
    Prop p;
    p.cls = cls;
    primitive_size(cls, rng, p);
    TriMesh m;
    Rng local(hash_key(scene.surface_key, 1));
    primitive_mesh(p, local, m);
    const float extent = std::max({p.w, p.d, p.h + p.elevation, 1e-3f});
    Eigen::Affine3f T = detail::place(Eigen::Vector3f::Zero(), yaw);
    T.linear() *= static_cast<float>(target) / extent;
    TriMesh placed;
    placed.append(m, T);
    scene.world.add(std::make_shared<TriangleBvh>(placed));
    scene.primitives = 1;
    scene.mode = "primitives";
    scene.type = to_string(cls);
  }
  scene.world.build();
  scene.furniture = 1;
  scene.interior = scene.world.bounds();
  scene.obstacles.push_back(scene.interior);
  scene.size = scene.interior.sizes().cast<double>();
  detail::finish_models(scene);
  return scene;
}

}  // namespace igasa::synth
