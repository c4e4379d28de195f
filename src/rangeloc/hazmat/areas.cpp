// Single-reading areas: every position from which some heading's first hit
// is at distance R (or within [R_lo, R_hi] with bounded noise).
//
// The stages, each a kernel called from rangeloc.hazmat.areas (see the
// module docstring of rangeloc.areas for the geometry and the proofs):
//
//   area_curves     candidate boundary curves (walls, lines parallel to the
//                   edges at distance R, grazing lines, circles of radius R
//                   about the vertices, conchoids through occluding
//                   vertices), each trimmed to where its feature exists;
//   area_prune      the curves without the arcs of vertex circles that
//                   cannot be boundary;
//   area_splits     polylines of the curves, their crossings (found on the
//                   polylines, refined by Newton steps on the exact forms)
//                   and T-junctions (a curve ending on another);
//   area_arrangement the arrangement of the stretches between consecutive
//                   splits: vertices, half-edges, face cycles, and a probe
//                   point in each face (decided by area_member);
//   area_boundary   the half-edges between in- and out-faces chained into
//                   simple rings, sampled within the output tolerance;
//   area_member     the membership predicate itself (for points);
//   area_visibility the visibility of a point within a radius (headings).
//
// Membership of a point p: some boundary point q with |p - q| in
// [R_lo, R_hi] is visible from p (the open segment pq lies in free space)
// and is approached from the free side of its wall.
#include <array>
#include <thread>
#include <tuple>
#include <unordered_map>

#include "common.hpp"
#include "grid.hpp"

namespace rangeloc {

namespace {

enum Kind : int64_t { LINE = 0, CIRCLE = 1, CONCHOID = 2 };
enum Role : int64_t { WALL = 0, PARALLEL = 1, GRAZING = 2, VERTEX = 3, OCCLUSION = 4, BITANGENT = 5 };

// The tolerances of the area kernels (copied from rangeloc.tolerance at
// import by rangeloc.hazmat.areas): ray_param -- relative slack of a blocking
// test's intersection parameters (a segment touching a wall's end point is
// blocked: the ray stops there); tangent_angle -- half-edges leaving a vertex
// within this angle of each other leave along the same tangent (ordered by
// curvature); probe_floor -- smallest probe offset, relative to the
// coordinates (above their rounding); direction_ulps -- a wall's direction is
// known to this many ulps of its coordinates over its length (two walls meet
// at a straight vertex when their turn is within that).
struct AreaTolerances {
    double ray_param = 1e-10;
    double tangent_angle = 1e-9;
    double probe_floor = 1e-11;
    double direction_ulps = 64;
};
AreaTolerances ATOL;

// ----------------------------------------------------------------------
// the workspace
struct Map {
    Points a, b, n;          // edge ends, free-side unit normals
    const int64_t* prev;     // the edge before edge k in its ring (ends at a[k])
    int64_t m = 0;
    GridView g;
    double scale = 1.0;      // bounding-box diagonal (metres)
    double along_slack = 0.0;  // runs_along's bound (metres), from the coordinates' size

    double dirx(int64_t e) const { return b.x(e) - a.x(e); }
    double diry(int64_t e) const { return b.y(e) - a.y(e); }
    double len(int64_t e) const { return std::hypot(dirx(e), diry(e)); }
    // Signed distance of (x, y) from the line of edge e, positive on its free side: from the
    // differences to the edge's start, which are exact near it, and not as n . (x, y) minus the
    // line's offset n . a, which cancel far from the origin (a pole 6.8e-6 m from a wall's line
    // at 3.6 km came out 5e-13 m off, a conchoid's end 4e-7 m off the circle it ends on).
    double side(int64_t e, double x, double y) const { return n.x(e) * (x - a.x(e)) + n.y(e) * (y - a.y(e)); }
};

// Per-thread scratch: a stamp per edge (each edge looked at once per query).
struct Scratch {
    std::vector<int64_t> seen;
    int64_t stamp = 0;
    std::vector<int64_t> list, near;  // near: a copy of list that outlives the next query
    std::vector<int64_t> seen_near;   // stamps of member's annulus search (blocking tests in between)
    int64_t stamp_near = 0;
    explicit Scratch(int64_t m) : seen(static_cast<size_t>(m), -1), seen_near(static_cast<size_t>(m), -1) {}
    int64_t next_stamp() { return ++stamp; }
};

// The vertex at the start of edge k: its edges, free cone and kind.
struct Vertex {
    double x, y;
    int64_t e_in, e_out;     // edge ending here, edge starting here
    double c0, width;        // free cone: ccw from angle c0 over width (radians)
    double nin_x, nin_y, nout_x, nout_y;
    int kind;                // +1 reflex (free cone wider than pi), -1 convex, 0 straight
};

Vertex vertex_of(const Map& M, int64_t k) {
    Vertex v;
    v.x = M.a.x(k);
    v.y = M.a.y(k);
    v.e_in = M.prev[k];
    v.e_out = k;
    double l_in = M.len(v.e_in), l_out = M.len(k);
    double t1x = -M.dirx(v.e_in) / l_in, t1y = -M.diry(v.e_in) / l_in;  // toward the previous vertex
    double t2x = M.dirx(k) / l_out, t2y = M.diry(k) / l_out;            // toward the next vertex
    v.nin_x = M.n.x(v.e_in);
    v.nin_y = M.n.y(v.e_in);
    v.nout_x = M.n.x(k);
    v.nout_y = M.n.y(k);
    double a1 = std::atan2(t1y, t1x), a2 = std::atan2(t2y, t2x);
    // The free side of the outgoing edge is on its normal's side: the free
    // cone turns from t2 toward n_out, on to t1.
    if (cross(t2x, t2y, v.nout_x, v.nout_y) > 0) {
        v.c0 = a2;
        v.width = pmod(a1 - a2, TWO_PI);
    } else {
        v.c0 = a1;
        v.width = pmod(a2 - a1, TWO_PI);
    }
    if (v.width == 0.0) v.width = TWO_PI;  // a spike: the free cone is everything but one direction
    double turn = v.nin_x * t2x + v.nin_y * t2y;  // > 0: the next edge goes into the free side
    // Collinear walls meet at a straight vertex; their directions are known only to
    // the rounding of their coordinates (DIRECTION_ULPS ulps over the shorter edge).
    double straight = ATOL.direction_ulps * std::numeric_limits<double>::epsilon() *
                      (std::max(std::fabs(v.x), std::fabs(v.y)) + M.scale) / std::min(l_in, l_out);
    v.kind = turn > straight ? -1 : (turn < -straight ? 1 : 0);
    return v;
}

// Whether the direction (x, y) from vertex v points into its free cone (open).
bool in_free_cone(const Vertex& v, double x, double y) {
    double s1 = x * v.nin_x + y * v.nin_y, s2 = x * v.nout_x + y * v.nout_y;
    if (v.kind < 0) return s1 > 0 && s2 > 0;
    if (v.kind > 0) return s1 > 0 || s2 > 0;
    return s1 > 0;
}

// ----------------------------------------------------------------------
// queries on the edge grid

// fn(e) for the edges meeting the closed annulus rin <= |x - p| <= rout, each
// once (deduplicated with `seen` and its stamp), in the order of the grid's
// cells (rows from the bottom, columns from the left); stops when fn returns
// true, and returns whether one did.
template <typename F>
bool visit_edges_near(const Map& M, double px, double py, double rin, double rout, std::vector<int64_t>& seen, int64_t stamp, F fn) {
    const GridView& g = M.g;
    double size = 1.0 / g.inv;
    int64_t iy0 = g.row(py - rout), iy1 = g.row(py + rout);
    int64_t ix0 = g.col(px - rout), ix1 = g.col(px + rout);
    double rin2 = rin * rin, rout2 = rout * rout;
    for (int64_t iy = iy0; iy <= iy1; ++iy) {
        double cy0 = g.y0 + iy * size, cy1 = cy0 + size;
        if (iy == 0) cy0 = -INF;
        if (iy == g.ny - 1) cy1 = INF;
        double dy = py < cy0 ? cy0 - py : (py > cy1 ? py - cy1 : 0.0);
        if (dy > rout) continue;
        for (int64_t ix = ix0; ix <= ix1; ++ix) {
            double cx0 = g.x0 + ix * size, cx1 = cx0 + size;
            if (ix == 0) cx0 = -INF;
            if (ix == g.nx - 1) cx1 = INF;
            double dx = px < cx0 ? cx0 - px : (px > cx1 ? px - cx1 : 0.0);
            if (dx * dx + dy * dy > rout2) continue;
            // a cell wholly inside the inner disc (its farthest point nearer than rin)
            // holds only edges that are either inside it too or reach out of the cell,
            // and those are listed in the cells they pass through as well
            double fx = std::max(std::fabs(px - cx0), std::fabs(px - cx1)), fy = std::max(std::fabs(py - cy0), std::fabs(py - cy1));
            if (fx * fx + fy * fy < rin2) continue;
            int64_t c = iy * g.nx + ix;
            for (int64_t s = g.start[c]; s < g.start[c + 1]; ++s) {
                int64_t e = g.items[s];
                if (seen[e] == stamp) continue;
                seen[e] = stamp;
                double ax = M.a.x(e) - px, ay = M.a.y(e) - py, bx = M.b.x(e) - px, by = M.b.y(e) - py;
                double far2 = std::max(ax * ax + ay * ay, bx * bx + by * by);
                if (far2 < rin2) continue;
                double ex = bx - ax, ey = by - ay;
                double L2 = ex * ex + ey * ey;
                double t = L2 > 0 ? std::clamp(-(ax * ex + ay * ey) / L2, 0.0, 1.0) : 0.0;
                double nx = ax + t * ex, ny = ay + t * ey;
                if (nx * nx + ny * ny > rout2) continue;
                if (fn(e)) return true;
            }
        }
    }
    return false;
}

// Edges meeting the closed annulus rin <= |x - p| <= rout (each once), into S.list.
void edges_near(const Map& M, double px, double py, double rin, double rout, Scratch& S) {
    S.list.clear();
    visit_edges_near(M, px, py, rin, rout, S.seen, S.next_stamp(), [&](int64_t e) {
        S.list.push_back(e);
        return false;
    });
}

// Whether a wall runs along a line of unit direction to rounding (den: the cross product of
// that direction and the wall's vector, metres): a wall's direction is known only to
// direction_ulps of the coordinates, and for such a wall the crossing parameters are
// quotients of rounding (willow: a wall on the line of a grazing line, 1e-13 off it in
// direction, "crossed" it 0.85 mm before its own end).  Like an exactly parallel wall it
// is not met; its ends are met as the ends of the walls beside it.
inline bool runs_along(const Map& M, double den) { return std::fabs(den) <= M.along_slack; }

// Whether an edge other than skip1/skip2 meets the segment p + t (q - p),
// t in (tlo, thi), inclusively at the edges' end points.
bool blocked(const Map& M, double px, double py, double qx, double qy, double tlo, double thi, int64_t skip1, int64_t skip2,
             Scratch& S) {
    const GridView& g = M.g;
    int64_t stamp = S.next_stamp();
    double dx = qx - px, dy = qy - py;
    double inv_len = 1.0 / std::hypot(dx, dy);  // (for runs_along, which takes a unit direction)
    double pad = 1e-9 * (1.0 + M.scale);
    int64_t iy1 = g.row(std::max(py, qy) + pad);
    for (int64_t iy = g.row(std::min(py, qy) - pad); iy <= iy1; ++iy) {
        auto [ix0, ix1] = g.row_cells(px, py, qx, qy, pad, iy);
        for (int64_t ix = ix0; ix <= ix1; ++ix) {
            int64_t c = iy * g.nx + ix;
            for (int64_t s = g.start[c]; s < g.start[c + 1]; ++s) {
                int64_t e = g.items[s];
                if (e == skip1 || e == skip2 || S.seen[e] == stamp) continue;
                S.seen[e] = stamp;
                double ex = M.b.x(e) - M.a.x(e), ey = M.b.y(e) - M.a.y(e);
                double den = dx * ey - dy * ex;
                if (runs_along(M, den * inv_len)) continue;
                double wx = M.a.x(e) - px, wy = M.a.y(e) - py;
                double t = (wx * ey - wy * ex) / den;
                double u = (wx * dy - wy * dx) / den;
                if (t > tlo && t < thi && u >= -ATOL.ray_param && u <= 1 + ATOL.ray_param) return true;
            }
        }
    }
    return false;
}

struct Hit {
    double t = INF;
    int64_t e = -1;
};

// First wall along o + t d (d unit), t in (tmin, reach], other than skip1/skip2.
Hit first_hit(const Map& M, double ox, double oy, double dx, double dy, double tmin, double reach, int64_t skip1, int64_t skip2,
              Scratch& S) {
    const GridView& g = M.g;
    int64_t stamp = S.next_stamp();
    double fx = ox + dx * reach, fy = oy + dy * reach;
    double pad = 1e-9 * (1.0 + M.scale);
    Hit best;
    int64_t iy1 = g.row(std::max(oy, fy) + pad);
    for (int64_t iy = g.row(std::min(oy, fy) - pad); iy <= iy1; ++iy) {
        auto [ix0, ix1] = g.row_cells(ox, oy, fx, fy, pad, iy);
        for (int64_t ix = ix0; ix <= ix1; ++ix) {
            int64_t c = iy * g.nx + ix;
            for (int64_t s = g.start[c]; s < g.start[c + 1]; ++s) {
                int64_t e = g.items[s];
                if (e == skip1 || e == skip2 || S.seen[e] == stamp) continue;
                S.seen[e] = stamp;
                double ex = M.b.x(e) - M.a.x(e), ey = M.b.y(e) - M.a.y(e);
                double den = dx * ey - dy * ex;
                if (runs_along(M, den)) continue;
                double wx = M.a.x(e) - ox, wy = M.a.y(e) - oy;
                double t = (wx * ey - wy * ex) / den;
                double u = (wx * dy - wy * dx) / den;
                if (t > tmin && t <= reach && u >= -ATOL.ray_param && u <= 1 + ATOL.ray_param && t < best.t) {
                    best.t = t;
                    best.e = e;
                }
            }
        }
    }
    return best;
}

// Points of edge e at distance R from p: parameters s in [0, L] along the unit direction (up to two).
int circle_edge(const Map& M, int64_t e, double px, double py, double R, double* s_out) {
    double L = M.len(e);
    double dx = M.dirx(e) / L, dy = M.diry(e) / L;
    double wx = M.a.x(e) - px, wy = M.a.y(e) - py;
    double bq = dx * wx + dy * wy;
    double cq = (wx * wx + wy * wy) - R * R;
    double disc = bq * bq - cq;
    if (disc < 0) return 0;
    double sq = std::sqrt(disc);
    // stable roots of s^2 + 2 bq s + cq = 0
    double q = bq >= 0 ? -(bq + sq) : -(bq - sq);
    double r1 = q, r2 = q != 0 ? cq / q : -bq;
    if (r1 > r2) std::swap(r1, r2);
    int k = 0;
    if (r1 >= 0 && r1 <= L) s_out[k++] = r1;
    if (r2 >= 0 && r2 <= L && (k == 0 || r2 != r1)) s_out[k++] = r2;
    return k;
}

// ----------------------------------------------------------------------
// membership of a point
struct Member {
    bool in = false;
    double qx = NaN, qy = NaN;  // a visible boundary point at a distance in [R_lo, R_hi]
    int64_t edge = -1;
};

Member member(const Map& M, const int64_t* nxt, double px, double py, double r_lo, double r_hi, Scratch& S) {
    Member out;
    double radii[2] = {r_lo, r_hi};
    int n_radii = r_hi > r_lo ? 2 : 1;
    // The edges of the annulus are tried as they are found (most points are inside:
    // the first visible crossing ends the search; the edges in the same order as a
    // listing would give them, so the same crossing is found).  Their own stamps:
    // the blocking tests take S.seen's.
    std::vector<int64_t>& seen = S.seen_near;
    bool found = visit_edges_near(M, px, py, r_lo, r_hi, seen, ++S.stamp_near, [&](int64_t e) {
        double side = M.n.x(e) * (px - M.a.x(e)) + M.n.y(e) * (py - M.a.y(e));
        if (!(side > 0)) return false;  // walls are hit from their free side only
        double L = M.len(e);
        double dx = M.dirx(e) / L, dy = M.diry(e) / L;
        for (int k = 0; k < n_radii; ++k) {
            double s[2];
            int ns = circle_edge(M, e, px, py, radii[k], s);
            for (int j = 0; j < ns; ++j) {
                double qx = M.a.x(e) + s[j] * dx, qy = M.a.y(e) + s[j] * dy;
                if (!blocked(M, px, py, qx, qy, 0.0, 1.0 - ATOL.ray_param, e, e, S)) {
                    out.in = true;
                    out.qx = qx;
                    out.qy = qy;
                    out.edge = e;
                    return true;
                }
            }
        }
        return false;
    });
    if (found || n_radii == 1) return out;
    std::vector<int64_t>& near = S.near;  // (the blocking tests below reuse S.list)
    // Noise: a visible piece of wall wholly inside the open annulus ends at a
    // visible vertex or at the shadow point behind an occluding vertex (which
    // may be nearer than r_lo: every vertex of the disc is looked at).
    edges_near(M, px, py, 0.0, r_hi, S);
    near.assign(S.list.begin(), S.list.end());
    for (int64_t e : near) {
        Vertex v = vertex_of(M, e);
        double wx = v.x - px, wy = v.y - py;
        double d = std::hypot(wx, wy);
        if (!(d < r_hi) || d == 0) continue;
        if (!in_free_cone(v, -wx, -wy)) continue;  // p must face the vertex from free space
        if (blocked(M, px, py, v.x, v.y, 0.0, 1.0 - ATOL.ray_param, v.e_in, v.e_out, S)) continue;
        if (d > r_lo) {
            out.in = true;
            out.qx = v.x;
            out.qy = v.y;
            out.edge = e;
            return out;
        }
        if (v.kind > 0 && in_free_cone(v, wx, wy)) {  // the ray grazes v and goes on
            Hit h = first_hit(M, v.x, v.y, wx / d, wy / d, 0.0, r_hi - d, v.e_in, v.e_out, S);
            if (h.e >= 0 && d + h.t > r_lo) {
                out.in = true;
                out.qx = v.x + wx / d * h.t;
                out.qy = v.y + wy / d * h.t;
                out.edge = h.e;
                return out;
            }
        }
    }
    (void)nxt;
    return out;
}

// ----------------------------------------------------------------------
// visibility of a point within a radius
struct Piece {
    double a0, a1;  // angles, a0 < a1
    int64_t e;      // first wall along every ray of (a0, a1) within the radius, -1: none
};

// The visibility of o within radius R over the directions c0 + [0, width],
// ignoring edges skip1 and skip2 (a vertex's own edges): pieces of constant
// first wall (or none within R), in increasing angle.
void visibility(const Map& M, double ox, double oy, double R, double c0, double width, int64_t skip1, int64_t skip2, Scratch& S,
                std::vector<Piece>& out) {
    out.clear();
    edges_near(M, ox, oy, 0.0, R, S);
    struct Span {
        double s, t;
        int64_t e;
    };
    std::vector<Span> spans;
    std::vector<double> ev;
    ev.push_back(0.0);
    ev.push_back(width);
    auto rel = [&](double x, double y) { return pmod(std::atan2(y - oy, x - ox) - c0, TWO_PI); };
    for (int64_t e : S.list) {
        if (e == skip1 || e == skip2) continue;
        double ax = M.a.x(e), ay = M.a.y(e), bx = M.b.x(e), by = M.b.y(e);
        double cr = cross(ax - ox, ay - oy, bx - ox, by - oy);
        if (cr == 0) continue;  // seen edge-on
        double ta = rel(ax, ay), tb = rel(bx, by);
        double s = cr > 0 ? ta : tb, t = cr > 0 ? tb : ta;  // ccw from s to t
        if (t < s) {
            spans.push_back({s, TWO_PI, e});
            spans.push_back({0.0, t, e});
        } else {
            spans.push_back({s, t, e});
        }
        ev.push_back(ta);
        ev.push_back(tb);
        double sc[2];
        int ns = circle_edge(M, e, ox, oy, R, sc);
        double L = M.len(e);
        for (int j = 0; j < ns; ++j) ev.push_back(rel(ax + sc[j] * M.dirx(e) / L, ay + sc[j] * M.diry(e) / L));
    }
    std::sort(ev.begin(), ev.end());
    std::sort(spans.begin(), spans.end(), [](const Span& p, const Span& q) { return p.s < q.s; });
    std::vector<Span> active;
    size_t next_span = 0;
    for (size_t i = 0; i + 1 < ev.size(); ++i) {
        double lo = ev[i], hi = ev[i + 1];
        if (lo >= width) break;
        hi = std::min(hi, width);
        if (!(hi > lo)) continue;
        double mid = 0.5 * (lo + hi);
        while (next_span < spans.size() && spans[next_span].s <= mid) active.push_back(spans[next_span++]);
        double best = INF;
        int64_t be = -1;
        double dx = std::cos(c0 + mid), dy = std::sin(c0 + mid);
        size_t keep = 0;
        for (size_t k = 0; k < active.size(); ++k) {
            const Span& sp = active[k];
            if (sp.t < mid) continue;  // ended: dropped
            active[keep++] = sp;
            int64_t e = sp.e;
            double ex = M.b.x(e) - M.a.x(e), ey = M.b.y(e) - M.a.y(e);
            double den = dx * ey - dy * ex;
            if (den == 0) continue;
            double wx = M.a.x(e) - ox, wy = M.a.y(e) - oy;
            double t = (wx * ey - wy * ex) / den;
            if (t > 0 && t < best) {
                best = t;
                be = e;
            }
        }
        active.resize(keep);
        int64_t e = best <= R ? be : -1;
        double a0 = c0 + lo, a1 = c0 + hi;
        if (!out.empty() && out.back().e == e && out.back().a1 == a0) out.back().a1 = a1;
        else out.push_back({a0, a1, e});
    }
}

// Distance from point (ox, oy) along the unit direction (ux, uy) to the line of edge e (INF if parallel or behind).
inline double line_distance(const Map& M, int64_t e, double ox, double oy, double ux, double uy) {
    double den = M.n.x(e) * ux + M.n.y(e) * uy;
    double t = -M.side(e, ox, oy) / den;
    return t > 0 ? t : INF;
}

// ----------------------------------------------------------------------
// curves
// (A conchoid's c is its base line's offset from the pole, n . (x - o) = c: rangeloc.hazmat.areas
// describes the table.)
struct Curve {
    int64_t kind, role, edge, vertex;
    double ox, oy, dx, dy, r, nx, ny, c, t0, t1;
};

constexpr int CURVE_F = 10;  // doubles per curve: ox oy dx dy r nx ny c t0 t1
constexpr int CURVE_I = 4;   // ints per curve: kind role edge vertex

struct Point2 {
    double x, y;
};

// sin t and cos t in one call where the C library has one (glibc's sincos runs the
// same argument reduction and polynomials as its sin and cos: the same values).
inline void sin_cos(double t, double& s, double& c) {
#if defined(__GLIBC__)
    ::sincos(t, &s, &c);
#else
    s = std::sin(t);
    c = std::cos(t);
#endif
}

// Position and derivative of curve C at parameter t.
inline void eval(const Curve& C, double t, double& x, double& y, double& dx, double& dy) {
    switch (C.kind) {
        case LINE:
            x = C.ox + t * C.dx;
            y = C.oy + t * C.dy;
            dx = C.dx;
            dy = C.dy;
            return;
        case CIRCLE: {
            double ct, st;
            sin_cos(t, st, ct);
            x = C.ox + C.r * ct;
            y = C.oy + C.r * st;
            dx = -C.r * st;
            dy = C.r * ct;
            return;
        }
        default: {
            double cw, sw;
            sin_cos(t, sw, cw);
            double den = C.nx * cw + C.ny * sw;
            double k = C.c;
            double T = k / den;
            double Tp = -k * (C.ny * cw - C.nx * sw) / (den * den);
            double f = T - C.r;
            x = C.ox + f * cw;
            y = C.oy + f * sw;
            dx = Tp * cw - f * sw;
            dy = Tp * sw + f * cw;
            return;
        }
    }
}

inline Point2 at(const Curve& C, double t) {
    double x, y, dx, dy;
    eval(C, t, x, y, dx, dy);
    return {x, y};
}

// A bound of |p''| over [t0, t1] (metres per radian^2, or 0 for lines).  A conchoid's
// bound needs its pole's direction psi and distance h to the base line, which depend on
// the curve only: ConchoidFrame holds them, computed once per curve (sampling evaluates
// the bound once per bisection).
struct ConchoidFrame {
    double psi, h;
    explicit ConchoidFrame(const Curve& C)
        // T = h sec(alpha), alpha = t - psi, -n = (cos psi, sin psi), h = distance of the pole to the base line.
        : psi(std::atan2(-C.ny, -C.nx)), h(-C.c) {}
};

double curvature_bound(const Curve& C, const ConchoidFrame& F, double t0, double t1) {
    if (C.kind == LINE) return 0.0;
    if (C.kind == CIRCLE) return C.r;
    double psi = F.psi, h = F.h;
    double a0 = std::remainder(t0 - psi, TWO_PI), a1 = std::remainder(t1 - psi, TWO_PI);
    double amax = std::max(std::fabs(a0), std::fabs(a1));
    if (a0 < 0 && a1 > 0) amax = std::max(amax, 0.0);
    double cmin = std::cos(std::min(amax, 0.5 * PI));
    if (!(cmin > 1e-300)) return INF;
    double S = 1.0 / cmin, Tn = std::sqrt(std::max(S * S - 1.0, 0.0));
    return std::fabs(h) * S * (2.0 * S * S - 1.0) + 2.0 * std::fabs(h) * S * Tn + std::max(C.r, std::fabs(h) * S);
}

// Parameters in [t0, t1] (both included, increasing) whose chords stay within tol of the curve.
void sample_params(const Curve& C, double t0, double t1, double tol, std::vector<double>& out) {
    out.clear();
    if (C.kind == LINE || !(t1 > t0)) {
        out.push_back(t0);
        if (t1 != t0) out.push_back(t1);
        return;
    }
    if (C.kind == CIRCLE) {
        double h = std::sqrt(8.0 * tol / C.r);
        int64_t n = std::max<int64_t>(1, static_cast<int64_t>(std::ceil((t1 - t0) / h)));
        n = std::min<int64_t>(n, 1 << 20);
        for (int64_t k = 0; k <= n; ++k) out.push_back(k == n ? t1 : t0 + (t1 - t0) * static_cast<double>(k) / n);
        return;
    }
    // Conchoids: halve until the bound of each stretch allows its chord.
    const ConchoidFrame F(C);
    std::vector<std::pair<double, double>> stack{{t0, t1}};
    out.push_back(t0);
    while (!stack.empty()) {
        auto [a, b] = stack.back();
        stack.pop_back();
        double M = curvature_bound(C, F, a, b);
        double h = b - a;
        if (M * h * h / 8.0 <= tol || h <= 1e-12 * (1.0 + std::fabs(a))) {
            out.push_back(b);
            continue;
        }
        double m = 0.5 * (a + b);
        stack.push_back({m, b});
        stack.push_back({a, m});
    }
}

// ----------------------------------------------------------------------
// stage 1: candidate curves
struct CurveSink {
    std::vector<Curve> curves;
    std::vector<std::pair<int64_t, double>> splits;  // (curve, parameter): known junctions
    double min_len;
    void add_split(double t) {
        const Curve& C = curves.back();
        if (t > C.t0 && t < C.t1) splits.push_back({static_cast<int64_t>(curves.size()) - 1, t});
    }
};

Curve line_curve(int64_t role, int64_t edge, int64_t vertex, double ox, double oy, double dx, double dy, double t0, double t1) {
    return Curve{LINE, role, edge, vertex, ox, oy, dx, dy, 0.0, 0.0, 0.0, 0.0, t0, t1};
}

// Whether rays beside a line, on the side of its normal (nx, ny), go on past the point
// (px, py) on it: every wall within tol of the point lies in the closed half-plane behind
// the line (an obstacle's corner exactly on the line, its walls turning away from that side,
// as on occupancy-grid maps where whole rows of corners share one grid line).
bool passes_beside(const Map& M, double px, double py, double nx, double ny, double tol, Scratch& S) {
    edges_near(M, px, py, 0.0, tol, S);
    double slack = ATOL.direction_ulps * std::numeric_limits<double>::epsilon() * (std::max(std::fabs(px), std::fabs(py)) + M.scale);
    for (int64_t f : S.list) {
        if (nx * (M.a.x(f) - px) + ny * (M.a.y(f) - py) > slack) return false;
        if (nx * (M.b.x(f) - px) + ny * (M.b.y(f) - py) > slack) return false;
    }
    return !S.list.empty();
}

// The vertex (the index of the edge that starts there) that a hit at (hx, hy) on wall e
// lies at, within tol; -1: the hit is inside the wall.
int64_t vertex_at(const Map& M, const int64_t* nxt, int64_t e, double hx, double hy, double tol) {
    if (std::hypot(hx - M.a.x(e), hy - M.a.y(e)) <= tol) return e;
    if (std::hypot(hx - M.b.x(e), hy - M.b.y(e)) <= tol) return nxt[e];
    return -1;
}

// Whether rays beside a line on the side of (nx, ny) go past the corner at (px, py) on it
// (passes_beside), or -- once, while !crossed -- past it on the other side, having crossed
// the line in the gap before it (a ray from beside a line crosses it at most once); the
// crossing turns (nx, ny) round and sets crossed.
bool goes_past(const Map& M, double px, double py, double& nx, double& ny, bool& crossed, double tol, Scratch& S) {
    if (passes_beside(M, px, py, nx, ny, tol, S)) return true;
    if (crossed || !passes_beside(M, px, py, -nx, -ny, tol, S)) return false;
    crossed = true;
    nx = -nx, ny = -ny;
    return true;
}

// The first wall along o + t d (d unit), t in (0, reach], other than skip1/skip2, that rays
// beside the line on the side of (nx, ny) do not go past: corners on the line whose walls
// all lie behind it are passed (passes_beside).  With cross_once, the rays may cross the
// line once, in a gap, to pass a corner whose walls lie on their side (a ray from beside a
// line crosses it at most once).  Returns that hit (t from o; e < 0: none).
Hit first_hit_beside(const Map& M, const int64_t* nxt, double ox, double oy, double dx, double dy, double reach,
                     int64_t skip1, int64_t skip2, double nx, double ny, Scratch& S, bool cross_once = false) {
    double sx = ox, sy = oy, at = 0.0, tmin = 0.0;
    bool crossed = !cross_once;
    for (int hop = 0; hop < 256; ++hop) {
        Hit h = first_hit(M, sx, sy, dx, dy, tmin, reach - at, skip1, skip2, S);
        if (h.e < 0) return h;
        double hx = sx + h.t * dx, hy = sy + h.t * dy;
        double tol_v = ATOL.ray_param * (at + h.t + M.len(h.e));
        int64_t vtx = vertex_at(M, nxt, h.e, hx, hy, tol_v);
        if (vtx < 0 || !goes_past(M, hx, hy, nx, ny, crossed, tol_v, S)) {
            h.t += at;
            return h;
        }
        Vertex U = vertex_of(M, vtx);
        at += h.t;
        sx = U.x, sy = U.y, skip1 = U.e_in, skip2 = U.e_out, tmin = tol_v;
    }
    return Hit{};  // (a longer line is only an extra candidate curve)
}

// Walls, parallel lines and grazing lines of edge e; circles and conchoids of the vertex at its start.
void curves_of_edge(const Map& M, const int64_t* nxt, int64_t e, double r_lo, double r_hi, Scratch& S, CurveSink& out,
                    std::vector<Piece>& vis) {
    double L = M.len(e);
    double tx = M.dirx(e) / L, ty = M.diry(e) / L;
    double nx = M.n.x(e), ny = M.n.y(e);
    double ax = M.a.x(e), ay = M.a.y(e), bx = M.b.x(e), by = M.b.y(e);
    // the wall itself
    out.curves.push_back(line_curve(WALL, e, -1, ax, ay, tx, ty, 0.0, L));
    out.curves.back().nx = bx;  // a wall's end vertex, exactly (o + L d is only within rounding of it)
    out.curves.back().ny = by;

    // Parallel line at r_hi: the feet q + R n whose perpendicular is free.
    {
        double R = r_hi;
        std::vector<std::pair<double, double>> blocked_runs;
        // cells over the rectangle's bounding box
        double xs[4] = {ax, bx, ax + R * nx, bx + R * nx}, ys[4] = {ay, by, ay + R * ny, by + R * ny};
        double x0 = *std::min_element(xs, xs + 4), x1 = *std::max_element(xs, xs + 4);
        double y0 = *std::min_element(ys, ys + 4), y1 = *std::max_element(ys, ys + 4);
        const GridView& g = M.g;
        int64_t stamp = S.next_stamp();
        double mu_eps = 1e-12 * (R + L);
        for (int64_t iy = g.row(y0); iy <= g.row(y1); ++iy)
            for (int64_t ix = g.col(x0); ix <= g.col(x1); ++ix) {
                int64_t c = iy * g.nx + ix;
                for (int64_t s = g.start[c]; s < g.start[c + 1]; ++s) {
                    int64_t f = g.items[s];
                    if (f == e || S.seen[f] == stamp) continue;
                    S.seen[f] = stamp;
                    // f in the rectangle's frame (lambda along e, mu along n), clipped to [0, L] x [0, R]
                    double l0 = (M.a.x(f) - ax) * tx + (M.a.y(f) - ay) * ty, m0 = (M.a.x(f) - ax) * nx + (M.a.y(f) - ay) * ny;
                    double l1 = (M.b.x(f) - ax) * tx + (M.b.y(f) - ay) * ty, m1 = (M.b.x(f) - ax) * nx + (M.b.y(f) - ay) * ny;
                    double u0 = 0.0, u1 = 1.0;
                    auto clip = [&](double p, double q) {  // keep p + q u >= 0
                        if (q == 0) return p >= 0;
                        double r = -p / q;
                        if (q > 0) u0 = std::max(u0, r);
                        else u1 = std::min(u1, r);
                        return u0 <= u1;
                    };
                    double dl = l1 - l0, dm = m1 - m0;
                    if (!clip(l0, dl) || !clip(L - l0, -dl) || !clip(m0, dm) || !clip(R - m0, -dm)) continue;
                    double mu_a = m0 + u0 * dm, mu_b = m0 + u1 * dm;
                    if (std::max(mu_a, mu_b) <= mu_eps) continue;  // touches the foot line only
                    double la = l0 + u0 * dl, lb = l0 + u1 * dl;
                    blocked_runs.push_back({std::min(la, lb), std::max(la, lb)});
                }
            }
        std::sort(blocked_runs.begin(), blocked_runs.end());
        double at_l = 0.0;
        auto emit = [&](double lo, double hi) {
            if (hi - lo <= out.min_len) return;
            out.curves.push_back(line_curve(PARALLEL, e, -1, ax + R * nx, ay + R * ny, tx, ty, lo, hi));
        };
        for (auto& [lo, hi] : blocked_runs) {
            if (lo > at_l) emit(at_l, std::min(lo, L));
            at_l = std::max(at_l, hi);
        }
        if (at_l < L) emit(at_l, L);
    }

    // Grazing lines: the extension of e beyond an end where the wall turns away.
    for (int end = 0; end < 2; ++end) {
        int64_t other = end == 0 ? nxt[e] : M.prev[e];
        double ox = end == 0 ? bx : ax, oy = end == 0 ? by : ay;
        double dx = end == 0 ? tx : -tx, dy = end == 0 ? ty : -ty;
        double lo_o = M.len(other);
        // direction of the other edge away from the shared vertex
        double odx = (end == 0 ? M.dirx(other) : -M.dirx(other)) / lo_o, ody = (end == 0 ? M.diry(other) : -M.diry(other)) / lo_o;
        // the other wall must turn away from the free side (not into it, nor go straight on)
        double straight = ATOL.direction_ulps * std::numeric_limits<double>::epsilon() *
                          (std::max(std::fabs(ox), std::fabs(oy)) + M.scale) / std::min(L, lo_o);
        if (!(nx * odx + ny * ody < -straight)) continue;
        // The wall seen edge-on is the whole chain of collinear walls that ends here.
        double chain = L;
        Vertex far = vertex_of(M, end == 0 ? e : nxt[e]);  // (set by the walk: where the chain ends)
        for (int64_t f = e, steps = 0; steps < M.m; ++steps) {
            int64_t g = end == 0 ? M.prev[f] : nxt[f];
            Vertex w = vertex_of(M, end == 0 ? f : g);  // the vertex between f and g
            far = w;
            if (w.kind != 0 || g == e) break;
            chain += M.len(g);
            f = g;
        }
        // Past that end, if it is an occluding vertex the line goes on by, what the line
        // meets next is seen edge-on from the line too, and vanishes with the chain as p
        // crosses it (a slit between collinear walls, with a wall read through it): the
        // line is a candidate wherever any of that is read within the bounds.
        double reach = chain;
        double ux = -dx, uy = -dy;  // from the end vertex along the chain
        auto along = [&](int64_t f, double sgn) {  // wall f runs along the line (sgn: its direction's sense)
            double lf = M.len(f);
            double c = (sgn * M.dirx(f) * uy - sgn * M.diry(f) * ux) / lf;
            double dot = (sgn * M.dirx(f) * ux + sgn * M.diry(f) * uy) / lf;
            double slack = ATOL.direction_ulps * std::numeric_limits<double>::epsilon() *
                           (std::max(std::fabs(M.a.x(f)), std::fabs(M.a.y(f))) + M.scale) / lf;
            return dot > 0 && std::fabs(c) <= slack;
        };
        // The side of the line the rays run on: e's free side, until (once) they cross it in a
        // gap -- a ray from beside the line crosses it at most once -- to pass a corner whose
        // walls lie on that side (a slit between a wall's end and an obstacle's corner).
        double snx = nx, sny = ny;
        bool crossed = false;
        for (int hop = 0; hop < 64 && far.kind > 0 && reach < r_hi && in_free_cone(far, ux, uy); ++hop) {
            Hit h = first_hit(M, far.x, far.y, ux, uy, 0.0, r_hi - reach, far.e_in, far.e_out, S);
            if (h.e < 0) break;  // the rest is read beyond the bounds
            double hx = far.x + h.t * ux, hy = far.y + h.t * uy;
            // Met at a vertex where a wall runs on along the line: that wall is read edge-on
            // over its length, and its chain is next.  Met across a wall (or at a vertex
            // with none running on): near the line that reading is one distance, which
            // bounds a region of positive area only between two bounds (with noise).
            double tol_v = ATOL.ray_param * (h.t + M.len(h.e));
            int64_t at = vertex_at(M, nxt, h.e, hx, hy, tol_v);
            int64_t f = -1;
            int step_end = 0;  // 0: on forward (from a wall's start to its end), 1: backward
            if (at >= 0) {
                Vertex U = vertex_of(M, at);
                if (along(U.e_out, 1.0)) f = U.e_out;
                else if (along(U.e_in, -1.0)) f = U.e_in, step_end = 1;
            }
            if (f < 0 && at >= 0 && goes_past(M, hx, hy, snx, sny, crossed, tol_v, S)) {
                far = vertex_of(M, at);  // a corner on the line, its walls behind the rays: seen past
                reach += h.t;
                continue;
            }
            if (f < 0) {
                if (r_hi > r_lo) reach += h.t;
                break;
            }
            reach += h.t + M.len(f);
            for (int64_t steps = 0; steps < M.m; ++steps) {
                int64_t g = step_end == 0 ? nxt[f] : M.prev[f];
                Vertex w = vertex_of(M, step_end == 0 ? g : f);  // the vertex after f along the line
                far = w;
                if (w.kind != 0) break;
                reach += M.len(g);
                f = g;
            }
        }
        double mu0 = std::max(0.0, r_lo - reach), mu1 = r_hi;
        // Positions on the line reach as far as it runs in free space beside the walls: past
        // corners on it whose walls lie behind it, rays beside it still see the chain, and
        // past one whose walls lie on e's free side, the rays crossing the line in the slit
        // before it.
        Hit h = first_hit_beside(M, nxt, ox, oy, dx, dy, mu1, e, other, nx, ny, S, true);
        if (h.e >= 0) mu1 = std::min(mu1, h.t);
        if (mu1 - mu0 <= out.min_len) continue;
        out.curves.push_back(line_curve(GRAZING, e, end == 0 ? nxt[e] : e, ox, oy, dx, dy, mu0, mu1));
    }

    // The vertex at the start of e: circles and (occluding vertices) conchoids.
    Vertex v = vertex_of(M, e);

    // Noise only -- bitangents: the ray from p grazes v and then another occluding
    // vertex u; the stretch of wall seen between them (ending at u, or the slit
    // beyond u) vanishes as p crosses that line, which bounds the region when the
    // vanishing point is at a distance within [r_lo, r_hi] and nothing else is.
    if (r_hi > r_lo && v.kind > 0) {
        edges_near(M, v.x, v.y, 0.0, r_hi, S);
        std::vector<int64_t> near(S.list);
        for (int64_t g : near) {
            if (g == v.e_in || g == v.e_out || g == nxt[v.e_out]) continue;  // v itself and its neighbours
            Vertex u = vertex_of(M, g);
            if (u.kind <= 0) continue;
            double wx = u.x - v.x, wy = u.y - v.y;
            double rho = std::hypot(wx, wy);
            if (!(rho > 0) || rho >= r_hi) continue;
            double dx = wx / rho, dy = wy / rho;
            // the line grazes both: the ray goes on past v and past u, both ways free locally
            if (!in_free_cone(v, dx, dy) || !in_free_cone(v, -dx, -dy) || !in_free_cone(u, dx, dy) || !in_free_cone(u, -dx, -dy)) continue;
            // Both walls of v lie on one side of the line (so do u's): the side away from v's
            // is where the rays that graze v run.  With u's walls on the same side (a row of
            // corners on one line, as on occupancy grids), rays beside the line go past every
            // corner on it whose walls lie behind it too.
            double px_ = -dy, py_ = dx;
            auto side = [&](const Vertex& w) {
                return px_ * (M.a.x(w.e_in) - w.x) + py_ * (M.a.y(w.e_in) - w.y) + px_ * (M.b.x(w.e_out) - w.x) +
                       py_ * (M.b.y(w.e_out) - w.y);
            };
            double sv = side(v), su = side(u);
            bool row = (sv > 0) == (su > 0) && sv != 0 && su != 0;
            double bnx = sv > 0 ? -px_ : px_, bny = sv > 0 ? -py_ : py_;
            if (row) {
                Hit h = first_hit_beside(M, nxt, v.x, v.y, dx, dy, rho * (1.0 - ATOL.ray_param), v.e_in, v.e_out, bnx, bny, S);
                if (h.e >= 0) continue;
            } else if (blocked(M, v.x, v.y, u.x, u.y, ATOL.ray_param, 1.0 - ATOL.ray_param, v.e_in, v.e_out, S)) {
                continue;
            }
            // (blocked by u's own edges only at u itself, which the open interval excludes)
            // Behind v the rays run on the side away from v's walls, and go past corners on
            // the line whose walls lie on v's side; beyond u, on the side away from u's walls
            // (v's side again unless the line separates the two: then they crossed it between).
            // (willow: a corner on the line behind v, its walls on v's side, stopped the
            // positions' walk there, and a 10 x 4 cm piece of the region was missing.)
            Hit back = first_hit_beside(M, nxt, v.x, v.y, -dx, -dy, r_hi, v.e_in, v.e_out, bnx, bny, S);
            double mu_max = back.e >= 0 ? back.t : r_hi;
            double ends[2] = {rho, INF};
            Hit beyond = first_hit_beside(M, nxt, u.x, u.y, dx, dy, r_hi - rho, u.e_in, u.e_out, row ? bnx : -bnx, row ? bny : -bny, S);
            if (beyond.e >= 0) ends[1] = rho + beyond.t;
            for (double reach : ends) {
                if (!(reach < r_hi)) continue;
                double mu0 = std::max(0.0, r_lo - reach), mu1 = std::min(mu_max, r_hi - reach);
                if (mu1 - mu0 <= out.min_len) continue;
                out.curves.push_back(line_curve(BITANGENT, -1, e, v.x, v.y, -dx, -dy, mu0, mu1));
            }
        }
    }
    double radii[2] = {r_lo, r_hi};
    int n_radii = r_hi > r_lo ? 2 : 1;
    for (int k = 0; k < n_radii; ++k) {
        double R = radii[k];
        if (!(R > 0)) continue;  // noise wider than the reading: no inner circle
        visibility(M, v.x, v.y, R, v.c0, v.width, v.e_in, v.e_out, S, vis);
        // circles: directions with no wall within R (the vertex seen from distance R)
        size_t first = out.curves.size();
        if (v.kind != 0) {
            double n_in = std::atan2(v.nin_y, v.nin_x), n_out = std::atan2(v.nout_y, v.nout_x);
            for (const Piece& p : vis) {
                if (p.e >= 0 || p.a1 - p.a0 <= 1e-15) continue;
                if (!out.curves.empty()) {
                    Curve& last = out.curves.back();
                    if (last.kind == CIRCLE && last.vertex == e && last.r == R && last.t1 == p.a0) {
                        last.t1 = p.a1;
                        continue;
                    }
                }
                out.curves.push_back(Curve{CIRCLE, VERTEX, -1, e, v.x, v.y, 0.0, 0.0, R, 0.0, 0.0, 0.0, p.a0, p.a1});
            }
            // junctions with the parallel lines of the vertex's edges (tangent there)
            for (size_t c = first; c < out.curves.size(); ++c) {
                Curve& C = out.curves[c];
                if (C.kind != CIRCLE) continue;
                for (double ang : {n_in, n_out}) {
                    double t = C.t0 + pmod(ang - C.t0, TWO_PI);
                    if (t > C.t0 && t < C.t1) out.splits.push_back({static_cast<int64_t>(c), t});
                }
            }
        }
        if (v.kind <= 0) continue;
        first = out.curves.size();
        // conchoids: the ray from p grazes v and hits wall f at distance T < R from v; |p - v| = R - T
        double W = v.width - PI;
        double cones[2][2] = {{v.c0, v.c0 + W}, {v.c0 + PI, v.c0 + PI + W}};
        for (auto& cone : cones) {
            for (const Piece& p : vis) {
                if (p.e < 0) continue;
                // A pole on the wall's line (a collinear wall seen edge-on): every ray through v
                // meets that line at v itself (T = 0), so no hit goes behind v -- and the curve's
                // formula would divide 0 by 0.
                double off = M.side(p.e, v.x, v.y);
                if (std::fabs(off) <= ATOL.direction_ulps * std::numeric_limits<double>::epsilon() *
                                          (std::max(std::fabs(v.x), std::fabs(v.y)) + M.scale))
                    continue;
                double f0 = std::max(p.a0, cone[0]), f1 = std::min(p.a1, cone[1]);
                if (!(f1 > f0)) continue;
                // backward pieces (directions + pi) split the range
                double back_shift = cone[0] == v.c0 ? PI : -PI;
                std::vector<std::array<double, 3>> parts;  // lo, hi, backward edge
                for (const Piece& q : vis) {
                    double b0 = std::max(f0, q.a0 - back_shift), b1 = std::min(f1, q.a1 - back_shift);
                    if (b1 > b0) parts.push_back({b0, b1, static_cast<double>(q.e)});
                }
                for (auto& part : parts) {
                    double lo = part[0], hi = part[1];
                    int64_t eb = static_cast<int64_t>(part[2]);
                    auto F = [&](double phi) {  // > 0: the backward ray is free for R - T
                        // (The backward ray's direction is minus the forward one: one sincos,
                        // in the thousands of evaluations of the searches below.)
                        double sp, cp;
                        sin_cos(phi, sp, cp);
                        double T = line_distance(M, p.e, v.x, v.y, cp, sp);
                        double B = eb < 0 ? INF : line_distance(M, eb, v.x, v.y, -cp, -sp);
                        return T + B - R;
                    };
                    std::vector<std::pair<double, double>> valid;
                    if (eb < 0) {
                        valid.push_back({lo, hi});
                    } else {
                        // F is convex (a sum of secants): find its minimum, then the roots on either side.
                        double x0 = lo, x3 = hi;
                        const double gr = 0.6180339887498949;
                        double x1 = x3 - gr * (x3 - x0), x2 = x0 + gr * (x3 - x0);
                        double f1v = F(x1), f2v = F(x2);
                        for (int it = 0; it < 100 && x3 - x0 > 1e-15 * (1 + std::fabs(x0)); ++it) {
                            if (f1v < f2v) {
                                x3 = x2;
                                x2 = x1;
                                f2v = f1v;
                                x1 = x3 - gr * (x3 - x0);
                                f1v = F(x1);
                            } else {
                                x0 = x1;
                                x1 = x2;
                                f1v = f2v;
                                x2 = x0 + gr * (x3 - x0);
                                f2v = F(x2);
                            }
                        }
                        double xm = 0.5 * (x0 + x3), fm = F(xm);
                        if (fm > 0) {
                            valid.push_back({lo, hi});
                        } else {
                            auto root = [&](double a, double b) {  // F(a) > 0 >= F(b) or the reverse
                                bool pa = F(a) > 0;
                                for (int it = 0; it < 200 && b - a > 0; ++it) {
                                    double m = 0.5 * (a + b);
                                    if (m <= a || m >= b) break;
                                    if ((F(m) > 0) == pa) a = m;
                                    else b = m;
                                }
                                return 0.5 * (a + b);
                            };
                            if (F(lo) > 0) valid.push_back({lo, root(lo, xm)});
                            if (F(hi) > 0) valid.push_back({root(xm, hi), hi});
                        }
                    }
                    for (auto& [y0, y1] : valid) {
                        if (!(y1 > y0)) continue;
                        Curve C{CONCHOID, OCCLUSION, p.e, e, v.x, v.y, 0.0, 0.0, R, M.n.x(p.e), M.n.y(p.e), -off, y0, y1};
                        if (!out.curves.empty()) {
                            Curve& last = out.curves.back();
                            if (last.kind == CONCHOID && last.vertex == e && last.edge == p.e && last.r == R && last.t1 == y0) {
                                last.t1 = y1;
                                continue;
                            }
                        }
                        out.curves.push_back(C);
                    }
                }
            }
        }
        // junctions with the parallel lines of the conchoids' walls (tangent at normal incidence)
        for (size_t c = first; c < out.curves.size(); ++c) {
            Curve& C = out.curves[c];
            if (C.kind != CONCHOID) continue;
            double psi = std::atan2(-C.ny, -C.nx);
            double t = C.t0 + pmod(psi - C.t0, TWO_PI);
            if (t > C.t0 && t < C.t1) out.splits.push_back({static_cast<int64_t>(c), t});
        }
    }
}

// ----------------------------------------------------------------------
// stage 2: crossings and T-junctions
struct Chord {
    int64_t curve;
    int64_t index;  // position in its curve's polyline: chord k joins samples k and k + 1
    double s0, s1;
    double x0, y0, x1, y1;
};

// A split of a curve: its parameter t (a root on the exact curve where one
// was found), the vertex point (x, y), and its place on the curve's polyline
// (chord index + fraction along it), which orders the splits.
struct Split {
    int64_t curve;
    double t, x, y;
    double pos;
};

// Newton steps on p_A(s) = p_B(u) from (s, u); true when converged (within the ranges, grown by slack).
bool refine_crossing(const Curve& A, const Curve& B, double& s, double& u, double& x, double& y, double slack_a, double slack_b,
                     double tol) {
    for (int it = 0; it < 30; ++it) {
        double xa, ya, dxa, dya, xb, yb, dxb, dyb;
        eval(A, s, xa, ya, dxa, dya);
        eval(B, u, xb, yb, dxb, dyb);
        double fx = xa - xb, fy = ya - yb;
        if (std::hypot(fx, fy) <= tol) {
            x = 0.5 * (xa + xb);
            y = 0.5 * (ya + yb);
            return s >= A.t0 - slack_a && s <= A.t1 + slack_a && u >= B.t0 - slack_b && u <= B.t1 + slack_b;
        }
        // [dxa -dxb; dya -dyb] [ds; du] = -[fx; fy]
        double det = dxa * (-dyb) - (-dxb) * dya;
        if (det == 0 || !std::isfinite(det)) return false;
        double ds = (-fx * (-dyb) - (-dxb) * (-fy)) / det;
        double du = (dxa * (-fy) - dya * (-fx)) / det;
        s += ds;
        u += du;
        if (!std::isfinite(s) || !std::isfinite(u)) return false;
    }
    return false;
}

// Parameter of the point of curve B nearest to (x, y), Newton from u (1-D, on (p - X) . p' = 0).
bool project(const Curve& B, double x, double y, double& u, double lo, double hi) {
    for (int it = 0; it < 30; ++it) {
        double px, py, dx, dy;
        eval(B, u, px, py, dx, dy);
        double g = (px - x) * dx + (py - y) * dy;
        // second derivative by a difference quotient of the derivative (only the step size depends on it)
        double h = 1e-7 * (1.0 + std::fabs(u));
        double px2, py2, dx2, dy2;
        eval(B, u + h, px2, py2, dx2, dy2);
        double g2 = (px2 - x) * dx2 + (py2 - y) * dy2;
        double dg = (g2 - g) / h;
        if (dg == 0 || !std::isfinite(dg)) return false;
        double step = g / dg;
        u -= step;
        u = std::clamp(u, lo, hi);
        if (std::fabs(step) <= 1e-15 * (1.0 + std::fabs(u))) return true;
    }
    return true;
}


// The open arc (lo, hi) (radians, hi - lo <= pi) of the directions u with
// u . w > 0 for each of the n vectors w; false if there is none.  (Each is
// a half circle: two arcs of at most pi meet in one arc at most.)
bool open_cone(const double (*w)[2], int n, double& lo, double& hi) {
    double th = std::atan2(w[0][1], w[0][0]);
    lo = th - 0.5 * PI;
    hi = th + 0.5 * PI;
    for (int i = 1; i < n; ++i) {
        double mid = 0.5 * (lo + hi);
        double t = mid + std::remainder(std::atan2(w[i][1], w[i][0]) - mid, TWO_PI);
        lo = std::max(lo, t - 0.5 * PI);
        hi = std::min(hi, t + 0.5 * PI);
        if (!(lo < hi)) return false;
    }
    return true;
}

// The pieces of a vertex circle that can be boundary, as parameter
// intervals appended to `kept` (other curves whole).  At p = v + r u on the
// circle of radius r about vertex v (edge e_in ending there, e_out starting
// there, unit directions t_in, t_out, free normals n_in, n_out), a crossing
// of the circle of radius r about p passes through v.  Where p is strictly
// in front of both edges (u . n_in > 0, u . n_out > 0) and the distance from
// p runs monotonically along e_in, through v, along e_out ((v - p) . t_in
// and (v - p) . t_out of one strict sign: u . t_in and u . t_out too), the
// crossing only passes from one edge to the other: on both sides of the
// circle near p there is a visible wall point at distance r (v is visible
// from p with room to spare inside the circle's piece, which exists only
// where the segment from v to p is free; the walls near v are e_in and
// e_out, both faced from their free side), so p is inside the region and no
// boundary.  Those two arcs (u . t_in, u . t_out both positive or both
// negative), shrunk by `margin` metres of arc at each end, are cut out.  (Their
// ends lie on other curves -- the walls' grazing lines at u = +-t_in, the
// parallel lines' ends at u = +-n_in, n_out --: the margin, far above the
// chords' error, keeps the cut ends off them, where the chords of two
// curves would cross at random.)
void prune_circle(const Map& M, const Curve& C, double margin, std::vector<std::pair<double, double>>& kept) {
    if (!(C.kind == CIRCLE && C.role == VERTEX && C.vertex >= 0 && C.vertex < M.m)) {
        kept.push_back({C.t0, C.t1});
        return;
    }
    int64_t eo = C.vertex, ei = M.prev[eo];
    double li = M.len(ei), lo_ = M.len(eo);
    double tin[2] = {M.dirx(ei) / li, M.diry(ei) / li}, tout[2] = {M.dirx(eo) / lo_, M.diry(eo) / lo_};
    std::vector<std::pair<double, double>> cut;
    for (int sign = 0; sign < 2; ++sign) {
        double f = sign == 0 ? 1.0 : -1.0;
        const double w[4][2] = {{M.n.x(ei), M.n.y(ei)}, {M.n.x(eo), M.n.y(eo)}, {f * tin[0], f * tin[1]}, {f * tout[0], f * tout[1]}};
        double a, b;
        if (!open_cone(w, 4, a, b)) continue;
        a += margin / C.r;
        b -= margin / C.r;
        if (!(a < b)) continue;
        // every turn of the arc that meets [t0, t1]
        for (double k = std::floor((C.t0 - b) / TWO_PI); k <= std::ceil((C.t1 - a) / TWO_PI); k += 1.0)
            if (a + k * TWO_PI < C.t1 && b + k * TWO_PI > C.t0) cut.push_back({a + k * TWO_PI, b + k * TWO_PI});
    }
    std::sort(cut.begin(), cut.end());
    double from = C.t0;
    for (auto [a, b] : cut) {
        if (a > from) kept.push_back({from, std::min(a, C.t1)});
        from = std::max(from, b);
        if (from >= C.t1) break;
    }
    if (from < C.t1) kept.push_back({from, C.t1});
}

}  // namespace

// ----------------------------------------------------------------------
// bindings
namespace {

// The arrays and the grid an AreaMap reads in place (the binding keeps the
// grid alive as long as the map; rangeloc.hazmat.areas keeps the arrays).
struct MapArgs {
    Mat2 a, b, n;
    IVec prev, next;
    const EdgeGrid* grid;
    double scale;
    double along_slack;
    Map view() const {
        Map M;
        M.a = Points(a);
        M.b = Points(b);
        M.n = Points(n);
        M.prev = prev.data();
        M.m = static_cast<int64_t>(a.shape(0));
        M.g = grid->view();
        M.scale = scale;
        M.along_slack = along_slack;
        return M;
    }
};

Curve curve_row(const double* f, const int64_t* k) {
    return Curve{k[0], k[1], k[2], k[3], f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8], f[9]};
}

std::vector<Curve> curves_of(const Mat& cf, const IMat& ci) {
    size_t n = cf.shape(0);
    if (cf.shape(1) != CURVE_F || ci.shape(0) != n || ci.shape(1) != CURVE_I) throw nb::value_error("curves: bad table shapes");
    std::vector<Curve> out(n);
    for (size_t r = 0; r < n; ++r) out[r] = curve_row(cf.data() + CURVE_F * r, ci.data() + CURVE_I * r);
    return out;
}

nb::tuple curves_to_numpy(const std::vector<Curve>& cs) {
    std::vector<double> f(cs.size() * CURVE_F);
    std::vector<int64_t> k(cs.size() * CURVE_I);
    for (size_t r = 0; r < cs.size(); ++r) {
        const Curve& C = cs[r];
        double* fr = f.data() + CURVE_F * r;
        fr[0] = C.ox, fr[1] = C.oy, fr[2] = C.dx, fr[3] = C.dy, fr[4] = C.r, fr[5] = C.nx, fr[6] = C.ny, fr[7] = C.c, fr[8] = C.t0, fr[9] = C.t1;
        int64_t* kr = k.data() + CURVE_I * r;
        kr[0] = C.kind, kr[1] = C.role, kr[2] = C.edge, kr[3] = C.vertex;
    }
    size_t n = cs.size();
    return nb::make_tuple(to_numpy(std::move(f), {n, static_cast<size_t>(CURVE_F)}), to_numpy(std::move(k), {n, static_cast<size_t>(CURVE_I)}));
}

}  // namespace

// Stage 1 for the edges (and the vertices at their starts) lo..hi.
nb::tuple area_curves(const MapArgs& A, double r_lo, double r_hi, int64_t lo, int64_t hi, double min_len) {
    Map M = A.view();
    CurveSink sink;
    sink.min_len = min_len;
    {
        nb::gil_scoped_release unlocked;
        Scratch S(M.m);
        std::vector<Piece> vis;
        for (int64_t e = lo; e < hi; ++e) curves_of_edge(M, A.next.data(), e, r_lo, r_hi, S, sink, vis);
    }
    std::vector<int64_t> sc;
    std::vector<double> st;
    for (auto& [c, t] : sink.splits) {
        sc.push_back(c);
        st.push_back(t);
    }
    nb::tuple tables = curves_to_numpy(sink.curves);
    return nb::make_tuple(tables[0], tables[1], to_numpy(std::move(sc)), to_numpy(std::move(st)));
}

// A uniform grid over chords (about one chord per cell), as CSR: cell -> chords.
struct ChordGrid {
    double xmin = 0, ymin = 0, inv = 1;
    int64_t nx = 1, ny = 1;
    std::vector<int64_t> start, items;
    int64_t cx(double x) const { return std::clamp<int64_t>(static_cast<int64_t>((x - xmin) * inv), 0, nx - 1); }
    int64_t cy(double y) const { return std::clamp<int64_t>(static_cast<int64_t>((y - ymin) * inv), 0, ny - 1); }
    // Over n boxes, box(k, x0, y0, x1, y1) giving box k's extent.
    template <typename Box>
    void build_boxes(size_t n, Box box) {
        double xmax = -INF, ymax = -INF;
        xmin = INF;
        ymin = INF;
        for (size_t k = 0; k < n; ++k) {
            double x0, y0, x1, y1;
            box(k, x0, y0, x1, y1);
            xmin = std::min(xmin, x0);
            ymin = std::min(ymin, y0);
            xmax = std::max(xmax, x1);
            ymax = std::max(ymax, y1);
        }
        if (n == 0) xmin = ymin = xmax = ymax = 0;
        double w = std::max(xmax - xmin, 1e-12), h = std::max(ymax - ymin, 1e-12);
        double cell = std::sqrt(w * h / std::max<double>(1.0, static_cast<double>(n)));
        cell = std::max(cell, 1e-9 * std::max(w, h));
        nx = std::max<int64_t>(1, std::min<int64_t>(8192, static_cast<int64_t>(std::ceil(w / cell))));
        ny = std::max<int64_t>(1, std::min<int64_t>(8192, static_cast<int64_t>(std::ceil(h / cell))));
        inv = 1.0 / std::max(w / nx, h / ny);
        start.assign(static_cast<size_t>(nx * ny + 1), 0);
        for (size_t k = 0; k < n; ++k) {
            double x0, y0, x1, y1;
            box(k, x0, y0, x1, y1);
            for (int64_t iy = cy(y0); iy <= cy(y1); ++iy)
                for (int64_t ix = cx(x0); ix <= cx(x1); ++ix) ++start[iy * nx + ix + 1];
        }
        for (size_t k = 1; k < start.size(); ++k) start[k] += start[k - 1];
        std::vector<int64_t> fill(start.begin(), start.end() - 1);
        items.assign(static_cast<size_t>(start.back()), 0);
        for (size_t k = 0; k < n; ++k) {
            double x0, y0, x1, y1;
            box(k, x0, y0, x1, y1);
            for (int64_t iy = cy(y0); iy <= cy(y1); ++iy)
                for (int64_t ix = cx(x0); ix <= cx(x1); ++ix) items[fill[iy * nx + ix]++] = static_cast<int64_t>(k);
        }
    }
    void build(const std::vector<Chord>& chords) {
        build_boxes(chords.size(), [&](size_t k, double& x0, double& y0, double& x1, double& y1) {
            const Chord& c = chords[k];
            x0 = std::min(c.x0, c.x1), y0 = std::min(c.y0, c.y1), x1 = std::max(c.x0, c.x1), y1 = std::max(c.y0, c.y1);
        });
    }
};

// Runs fn(lo, hi, k) over [0, n) in up to `threads` contiguous chunks k, on that
// many threads; small inputs stay on the calling thread (starting a thread costs
// more than they do, and much more on a loaded machine).
template <typename F>
void parallel_chunks(size_t n, int threads, F fn) {
    int t = std::max(1, std::min<int>(threads, static_cast<int>(n / 16384) + 1));
    if (t == 1) {
        fn(0, n, 0);
        return;
    }
    std::vector<std::thread> pool;
    for (int k = 0; k < t; ++k) pool.emplace_back(fn, n * k / t, n * (k + 1) / t, k);
    for (auto& th : pool) th.join();
}

// Polylines of all curves (CSR samples) and their chords.
struct Polylines {
    std::vector<int64_t> start{0};
    std::vector<double> t, x, y;
    std::vector<Chord> chords;

    // Room for the polylines of curves [lo, hi), `points(c)` points each (a guess may be
    // low: the vectors then grow) and their junctions: growing by doubling would copy them.
    template <class F>
    void reserve(const std::vector<std::vector<double>>& extra, size_t lo, size_t hi, F points) {
        size_t n = 0;
        for (size_t c = lo; c < hi; ++c) n += points(c) + extra[c].size();
        start.reserve(start.size() + (hi - lo)), t.reserve(t.size() + n), x.reserve(x.size() + n), y.reserve(y.size() + n);
        chords.reserve(chords.size() + n);
    }
    void append(const Curve& C, int64_t c, const double* ts, size_t m) {
        size_t base = t.size();
        for (size_t k = 0; k < m; ++k) {
            Point2 q = at(C, ts[k]);
            if (C.role == WALL && k + 1 == m) q = {C.nx, C.ny};  // walls end exactly at their vertex
            t.push_back(ts[k]);
            x.push_back(q.x);
            y.push_back(q.y);
            if (k > 0) chords.push_back({c, static_cast<int64_t>(k - 1), ts[k - 1], ts[k], x[base + k - 1], y[base + k - 1], q.x, q.y});
        }
        start.push_back(static_cast<int64_t>(t.size()));
    }
    // The polyline through the sorted samples a (points ax, ay, already on the curve) and the
    // sorted parameters e: what append gives for the sorted union of both, without evaluating
    // the curve again at the samples it has (a wall's last point is its vertex, as in append).
    void merge(const Curve& C, int64_t c, const double* a, const double* ax, const double* ay, size_t m, const double* e, size_t n) {
        size_t base = t.size(), i = 0, j = 0;
        while (i < m || j < n) {
            bool old = j == n || (i < m && a[i] <= e[j]);
            double tk = old ? a[i] : e[j];
            if (old && j < n && e[j] == tk) ++j;  // a junction at a sample: the sample
            if (t.size() > base && t.back() == tk) {  // repeated parameter: its first point stays
                old ? ++i : ++j;
                continue;
            }
            Point2 q = old ? Point2{ax[i], ay[i]} : at(C, tk);
            old ? ++i : ++j;
            t.push_back(tk);
            x.push_back(q.x);
            y.push_back(q.y);
        }
        size_t k1 = t.size();
        if (C.role == WALL && k1 > base) {
            // the vertex ends the wall; a sample that ended it before and no longer does is a point of the curve again
            if (m > 0 && t.back() != a[m - 1]) {
                for (size_t k = k1; k-- > base;) {
                    if (t[k] == a[m - 1]) {
                        Point2 q = at(C, t[k]);
                        x[k] = q.x;
                        y[k] = q.y;
                        break;
                    }
                }
            }
            x.back() = C.nx;
            y.back() = C.ny;
        }
        for (size_t k = base + 1; k < k1; ++k)
            chords.push_back({c, static_cast<int64_t>(k - 1 - base), t[k - 1], t[k], x[k - 1], y[k - 1], x[k], y[k]});
        start.push_back(static_cast<int64_t>(t.size()));
    }
    // concatenate per-thread parts (curves in order)
    void join(std::vector<Polylines>& parts) {
        size_t nt = t.size(), nch = chords.size(), ns = start.size();
        for (const Polylines& q : parts) nt += q.t.size(), nch += q.chords.size(), ns += q.start.size() - 1;
        if (t.empty() && !parts.empty()) {  // the first part becomes this one (no copy)
            std::swap(*this, parts.front());
            parts.front() = Polylines();
        }
        start.reserve(ns), t.reserve(nt), x.reserve(nt), y.reserve(nt), chords.reserve(nch);
        for (Polylines& q : parts) {
            int64_t off = static_cast<int64_t>(t.size());
            for (size_t k = 1; k < q.start.size(); ++k) start.push_back(q.start[k] + off);
            t.insert(t.end(), q.t.begin(), q.t.end());
            x.insert(x.end(), q.x.begin(), q.x.end());
            y.insert(y.end(), q.y.begin(), q.y.end());
            chords.insert(chords.end(), q.chords.begin(), q.chords.end());
        }
    }
    // every curve sampled within tol, through its known junctions
    void build(const std::vector<Curve>& cs, const std::vector<std::vector<double>>& extra, double tol, int threads) {
        std::vector<Polylines> parts(static_cast<size_t>(std::max(1, threads)));
        std::vector<size_t> used(parts.size(), 0);
        parallel_chunks(cs.size(), threads, [&](size_t lo, size_t hi, int k) {
            Polylines& P = parts[static_cast<size_t>(k)];
            P.reserve(extra, lo, hi, [&](size_t c) -> size_t {
                const Curve& C = cs[c];
                if (C.kind == LINE || !(C.t1 > C.t0)) return 2;
                double n = C.kind == CIRCLE ? (C.t1 - C.t0) / std::sqrt(8.0 * tol / C.r) : 14.0;
                return (n >= 0.0 && n < 1048576.0 ? static_cast<size_t>(n) : 14) + 2;  // (a guess only: NaN guessed too)
            });
            std::vector<double> ts;
            for (size_t c = lo; c < hi; ++c) {
                sample_params(cs[c], cs[c].t0, cs[c].t1, tol, ts);
                if (!extra[c].empty()) {  // junctions become polyline vertices: the polyline passes through them
                    ts.insert(ts.end(), extra[c].begin(), extra[c].end());
                    std::sort(ts.begin(), ts.end());
                    ts.erase(std::unique(ts.begin(), ts.end()), ts.end());
                }
                P.append(cs[c], static_cast<int64_t>(c), ts.data(), ts.size());
            }
            used[static_cast<size_t>(k)] = 1;
        });
        join(parts);
    }
    // the same polylines, through more junctions (earlier samples kept)
    Polylines with(const std::vector<Curve>& cs, const std::vector<std::vector<double>>& extra, int threads) const {
        std::vector<Polylines> parts(static_cast<size_t>(std::max(1, threads)));
        parallel_chunks(cs.size(), threads, [&](size_t lo, size_t hi, int k) {
            Polylines& P = parts[static_cast<size_t>(k)];
            P.reserve(extra, lo, hi, [&](size_t c) { return static_cast<size_t>(start[c + 1] - start[c]); });
            std::vector<double> ts;
            for (size_t c = lo; c < hi; ++c) {
                const double* a = t.data() + start[c];
                size_t m = static_cast<size_t>(start[c + 1] - start[c]);
                if (extra[c].empty()) {
                    size_t base = P.t.size();
                    P.t.insert(P.t.end(), a, a + m);
                    P.x.insert(P.x.end(), x.begin() + start[c], x.begin() + start[c + 1]);
                    P.y.insert(P.y.end(), y.begin() + start[c], y.begin() + start[c + 1]);
                    for (size_t q = 1; q < m; ++q)
                        P.chords.push_back({static_cast<int64_t>(c), static_cast<int64_t>(q - 1), a[q - 1], a[q], P.x[base + q - 1], P.y[base + q - 1],
                                            P.x[base + q], P.y[base + q]});
                    P.start.push_back(static_cast<int64_t>(P.t.size()));
                    continue;
                }
                ts.assign(extra[c].begin(), extra[c].end());
                std::sort(ts.begin(), ts.end());
                P.merge(cs[c], static_cast<int64_t>(c), a, x.data() + start[c], y.data() + start[c], m, ts.data(), ts.size());
            }
        });
        Polylines out;
        out.join(parts);
        return out;
    }
};

// Stage 2: polylines (chords within tol of the curves), their T-junctions and
// crossings, and the curves cut into stretches.
//
// The topology comes from the polylines: every crossing of two chords of
// different curves is a vertex, placed at the chords' crossing point, and
// every junction of a curve ending on another (a T-junction: an end point or
// known junction within `snap` of another curve, found near its chords and
// projected on the exact curve) is made a vertex of that curve's polyline
// before the crossings are looked for; so the stretches' polylines meet only
// at vertices (a planar straight-line arrangement, whatever the exact curves
// do within the chords' error).  Its parameters come from the exact curves:
// Newton steps from the chords' crossing on the exact forms, kept when they
// converge (to `newton`) within the two chords, else the chords' parameters
// (counted as approximate: curves nearly tangent there, or not crossing at
// all within the error).  Returns the stretches (curve, t0 <= t1, P0 (n, 2),
// P1 (n, 2)), their polylines (points (m, 2), the parameter of each point --
// interior points lie exactly on the curve --, starts (n + 1)), and counters
// (crossings, approximate crossings, T-junctions).
nb::tuple area_splits(const Mat& cf, const IMat& ci, IVec known_c, Vec known_t, double tol, double snap, double newton, int threads) {
    std::vector<Curve> cs = curves_of(cf, ci);
    size_t nk = known_c.shape(0);
    size_t nc = cs.size();
    std::vector<int64_t> out_c, line_start{0};
    std::vector<double> out_t0, out_t1, out_p0, out_p1, line_xy, line_t;
    int64_t n_cross = 0, n_approx = 0, n_tee = 0;
    {
        nb::gil_scoped_release unlocked;
        // pass 1: polylines through the known junctions, and the T-junctions on them
        std::vector<std::vector<double>> extra(nc);
        for (size_t k = 0; k < nk; ++k) extra[known_c.data()[k]].push_back(known_t.data()[k]);
        Polylines L;
        L.build(cs, extra, tol, threads);
        std::vector<Split> specials;
        specials.reserve(2 * nc + nk);
        for (size_t c = 0; c < nc; ++c) {
            specials.push_back({static_cast<int64_t>(c), cs[c].t0, L.x[L.start[c]], L.y[L.start[c]], 0.0});
            specials.push_back({static_cast<int64_t>(c), cs[c].t1, L.x[L.start[c + 1] - 1], L.y[L.start[c + 1] - 1], 0.0});
        }
        for (size_t k = 0; k < nk; ++k) {
            int64_t c = known_c.data()[k];
            Point2 p = at(cs[c], known_t.data()[k]);
            specials.push_back({c, known_t.data()[k], p.x, p.y, 0.0});
        }
        double near = tol * 1.5 + snap;
        // Every (special point, chord of another curve within `near` of it) pair: the
        // points (a few per curve) on a uniform grid of their own, each chord looking
        // in the cells its box grown by `near` meets (cheaper than a grid of the many
        // chords; the pairs, and so the junctions, are the same).
        double sx0 = INF, sy0 = INF, sx1 = -INF, sy1 = -INF;
        for (const Split& X : specials) {
            sx0 = std::min(sx0, X.x), sy0 = std::min(sy0, X.y), sx1 = std::max(sx1, X.x), sy1 = std::max(sy1, X.y);
        }
        if (specials.empty()) sx0 = sy0 = sx1 = sy1 = 0;
        double sw = std::max(sx1 - sx0, 1e-12), sh = std::max(sy1 - sy0, 1e-12);
        double scell = std::max(std::sqrt(sw * sh / std::max<double>(1.0, static_cast<double>(specials.size()))), 1e-9 * std::max(sw, sh));
        int64_t snx = std::max<int64_t>(1, std::min<int64_t>(4096, static_cast<int64_t>(std::ceil(sw / scell))));
        int64_t sny = std::max<int64_t>(1, std::min<int64_t>(4096, static_cast<int64_t>(std::ceil(sh / scell))));
        double sinv = 1.0 / std::max(sw / snx, sh / sny);
        auto scx = [&](double x) { return std::clamp<int64_t>(static_cast<int64_t>((x - sx0) * sinv), 0, snx - 1); };
        auto scy = [&](double y) { return std::clamp<int64_t>(static_cast<int64_t>((y - sy0) * sinv), 0, sny - 1); };
        std::vector<int64_t> sstart(static_cast<size_t>(snx * sny + 1), 0), sitems(specials.size());
        for (const Split& X : specials) ++sstart[scy(X.y) * snx + scx(X.x) + 1];
        for (size_t k = 1; k < sstart.size(); ++k) sstart[k] += sstart[k - 1];
        {
            std::vector<int64_t> fill(sstart.begin(), sstart.end() - 1);
            for (size_t q = 0; q < specials.size(); ++q) sitems[fill[scy(specials[q].y) * snx + scx(specials[q].x)]++] = static_cast<int64_t>(q);
        }
        std::vector<std::vector<std::pair<int64_t, double>>> found(static_cast<size_t>(std::max(1, threads)));
        std::vector<int64_t> tees(found.size(), 0);
        parallel_chunks(L.chords.size(), threads, [&](size_t lo, size_t hi, int th) {
            auto& out = found[static_cast<size_t>(th)];
            for (size_t qc = lo; qc < hi; ++qc) {
                const Chord& Q = L.chords[qc];
                int64_t ix0 = scx(std::min(Q.x0, Q.x1) - near), ix1 = scx(std::max(Q.x0, Q.x1) + near);
                int64_t iy0 = scy(std::min(Q.y0, Q.y1) - near), iy1 = scy(std::max(Q.y0, Q.y1) + near);
                for (int64_t iy = iy0; iy <= iy1; ++iy)
                    for (int64_t ix = ix0; ix <= ix1; ++ix) {
                        int64_t cellid = iy * snx + ix;
                        for (int64_t it = sstart[cellid]; it < sstart[cellid + 1]; ++it) {
                            const Split& X = specials[sitems[it]];
                            if (Q.curve == X.curve) continue;
                            double dx = Q.x1 - Q.x0, dy = Q.y1 - Q.y0;
                            double L2 = dx * dx + dy * dy;
                            double f = L2 > 0 ? std::clamp(((X.x - Q.x0) * dx + (X.y - Q.y0) * dy) / L2, 0.0, 1.0) : 0.0;
                            double ex = Q.x0 + f * dx - X.x, ey = Q.y0 + f * dy - X.y;
                            if (ex * ex + ey * ey > near * near) continue;
                            const Curve& B = cs[Q.curve];
                            double u = Q.s0 + f * (Q.s1 - Q.s0);
                            double ulo = std::max(std::min(Q.s0, Q.s1) - std::fabs(Q.s1 - Q.s0), B.t0);
                            double uhi = std::min(std::max(Q.s0, Q.s1) + std::fabs(Q.s1 - Q.s0), B.t1);
                            if (!(uhi >= ulo)) continue;
                            u = std::clamp(u, ulo, uhi);
                            project(B, X.x, X.y, u, ulo, uhi);
                            Point2 p = at(B, u);
                            if (std::hypot(p.x - X.x, p.y - X.y) <= snap && u > B.t0 && u < B.t1) {
                                out.push_back({Q.curve, u});
                                ++tees[static_cast<size_t>(th)];
                            }
                        }
                    }
            }
        });
        for (size_t th = 0; th < found.size(); ++th) {
            for (auto& [c, u] : found[th]) extra[c].push_back(u);
            n_tee += tees[th];
        }
        // pass 2: the final polylines (through every junction) and their crossings
        L = L.with(cs, extra, threads);
        ChordGrid G;
        G.build(L.chords);
        std::vector<Split> splits;
        double ext = 1e-9;  // chords are grown by this fraction: crossings at shared chord ends are found
        // Whether the two curves' polylines both pass through one vertex (within snap) within
        // the chords' error of (x, y): curves meeting there, tangent (a conchoid and its wall's
        // parallel line at normal incidence, say), agree to second order beside it, so Newton
        // "converges" anywhere near, and their polylines may weave across each other within
        // the chords' error.  Such a crossing is that vertex again; a split a hair away would
        // leave a micro-stretch whose direction is rounding, and the angular order about the
        // two vertices (all the faces are made of) would be anyone's.
        auto beside_shared_vertex = [&](const Chord& P, const Chord& Q, double x, double y) {
            // (Only where a stretch from that vertex to (x, y) would have a direction known to
            // worse than 1e-6 rad, direction_ulps of the coordinates over its length: farther
            // out the crossing is real, and skipping it left two polylines crossing without a
            // vertex -- a circle, a parallel line and a conchoid tangent within the chords' error
            // of a 1 m map, 5e-5 m from their shared vertex, and a face leaked across them.)
            double unsure = ATOL.direction_ulps * std::numeric_limits<double>::epsilon() * (std::fabs(x) + std::fabs(y) + tol) * 1e6;
            double reach = std::min(2.0 * tol + snap, std::max(snap, unsure));
            // (squared distances: the comparisons are those of the distances, but for rounding at the thresholds)
            double reach2 = reach * reach, snap2 = snap * snap;
            auto d2 = [](double ex, double ey) { return ex * ex + ey * ey; };
            // the polyline points of a chord's curve next to it (the chord's ends and theirs), near (x, y)
            auto near_pts = [&](const Chord& C, int64_t (&out)[4]) {
                int n_out = 0;
                int64_t a = L.start[C.curve], b = L.start[C.curve + 1];
                for (int64_t k = std::max(a, a + C.index - 1); k <= std::min(b - 1, a + C.index + 2); ++k)
                    if (d2(L.x[k] - x, L.y[k] - y) <= reach2) out[n_out++] = k;
                return n_out;
            };
            int64_t pa[4], pb[4];
            int na = near_pts(P, pa);
            if (na == 0) return false;
            int nb_ = near_pts(Q, pb);
            for (int i = 0; i < na; ++i)
                for (int j = 0; j < nb_; ++j)
                    if (d2(L.x[pa[i]] - L.x[pb[j]], L.y[pa[i]] - L.y[pb[j]]) <= snap2 && d2(L.x[pa[i]] - x, L.y[pa[i]] - y) > snap2)
                        return true;
            return false;
        };
        std::vector<std::vector<Split>> parts(static_cast<size_t>(std::max(1, threads)));
        std::vector<int64_t> ncross(parts.size(), 0), napprox(parts.size(), 0);
        parallel_chunks(static_cast<size_t>(G.nx * G.ny), threads, [&](size_t lo, size_t hi, int th) {
            auto& part = parts[static_cast<size_t>(th)];
            for (int64_t cellid = static_cast<int64_t>(lo); cellid < static_cast<int64_t>(hi); ++cellid) {
                int64_t i0 = G.start[cellid], i1 = G.start[cellid + 1];
                for (int64_t i = i0; i < i1; ++i) {
                    const Chord& P = L.chords[G.items[i]];
                    const Curve& A = cs[P.curve];
                    for (int64_t j = i + 1; j < i1; ++j) {
                        const Chord& Q = L.chords[G.items[j]];
                        if (P.curve == Q.curve) continue;
                        const Curve& B = cs[Q.curve];
                        if (A.role == WALL && B.role == WALL) continue;  // walls meet at their end points only
                        double d1x = P.x1 - P.x0, d1y = P.y1 - P.y0, d2x = Q.x1 - Q.x0, d2y = Q.y1 - Q.y0;
                        double den = cross(d1x, d1y, d2x, d2y);
                        if (den == 0) continue;
                        double wx = Q.x0 - P.x0, wy = Q.y0 - P.y0;
                        double al = cross(wx, wy, d2x, d2y) / den, be = cross(wx, wy, d1x, d1y) / den;
                        if (al < -ext || al > 1 + ext || be < -ext || be > 1 + ext) continue;
                        double ix = P.x0 + al * d1x, iy = P.y0 + al * d1y;
                        {
                            // A crossing is a point of both chords, to the vertex snap.  Chords
                            // along one line to rounding have "crossing" parameters that may
                            // describe two different points (a conchoid leaving its pole along the
                            // wall that ends there, the chords end to end: 1.5 m apart; a vertex
                            // circle touching a wall, its first chord 1.5 um beyond the wall's
                            // last), and a split at either would tear a curve from its vertex.
                            // The point that lies on both chords is kept, if one does; else, as
                            // below, such chords make no crossing: their overlap's ends are
                            // T-junctions or shared end points.
                            double snap2 = snap * snap;
                            if (!(point_segment_dist2(ix, iy, Q.x0, Q.y0, Q.x1, Q.y1) <= snap2)) {
                                double jx = Q.x0 + be * d2x, jy = Q.y0 + be * d2y;
                                if (!(point_segment_dist2(jx, jy, P.x0, P.y0, P.x1, P.y1) <= snap2)) continue;
                                double L1 = d1x * d1x + d1y * d1y;
                                al = L1 > 0 ? ((jx - P.x0) * d1x + (jy - P.y0) * d1y) / L1 : 0.0;
                                ix = jx;
                                iy = jy;
                            }
                        }
                        {
                            // Counted in its own cell only: the crossing point's, within the cells
                            // both chords are listed in (rounding may put a crossing on a cell's side
                            // just beyond a chord's box: square [-2, 2]^2, D = 1 +- 0.25, the
                            // crossing at (-0.75, 0.75) of two parallel lines was in no cell).
                            int64_t gx = std::min(std::max(G.cx(ix), std::max(G.cx(std::min(P.x0, P.x1)), G.cx(std::min(Q.x0, Q.x1)))),
                                                  std::min(G.cx(std::max(P.x0, P.x1)), G.cx(std::max(Q.x0, Q.x1))));
                            int64_t gy = std::min(std::max(G.cy(iy), std::max(G.cy(std::min(P.y0, P.y1)), G.cy(std::min(Q.y0, Q.y1)))),
                                                  std::min(G.cy(std::max(P.y0, P.y1)), G.cy(std::max(Q.y0, Q.y1))));
                            if (gy * G.nx + gx != cellid) continue;
                        }
                        al = std::clamp(al, 0.0, 1.0);
                        be = std::clamp(be, 0.0, 1.0);
                        double s = P.s0 + al * (P.s1 - P.s0), u = Q.s0 + be * (Q.s1 - Q.s0);
                        double s_try = s, u_try = u, xr, yr;
                        // The root is kept if it lies within the two chords (grown by a tenth):
                        // a root farther off belongs to other chords (the twin of a nearly
                        // double root), and would not describe this vertex.
                        double wa = 0.1 * std::fabs(P.s1 - P.s0) + 1e-15, wb = 0.1 * std::fabs(Q.s1 - Q.s0) + 1e-15;
                        // (and within the chords' error of their crossing: the exact pieces then end
                        // within the tolerance of the vertex the rings are drawn through)
                        if (beside_shared_vertex(P, Q, ix, iy)) continue;
                        // Two lines along one line (a bitangent and a grazing line on a row of
                        // collinear walls): Newton "converges" anywhere along their overlap, and
                        // splits there, a rounding apart on each pair of a stack of such lines,
                        // left stretches overlapping without common vertices (their order about
                        // the vertices then not mirrored: a hole's face leaked into a sliver).
                        // As below, they make no crossing: the overlap's ends are T-junctions.
                        bool along = std::fabs(den) <= ATOL.tangent_angle * std::hypot(d1x, d1y) * std::hypot(d2x, d2y);  // one line, to rounding
                        if (A.kind == LINE && B.kind == LINE && along) continue;
                        bool ok = refine_crossing(A, B, s_try, u_try, xr, yr, wa, wb, newton) &&
                                  s_try >= std::min(P.s0, P.s1) - wa && s_try <= std::max(P.s0, P.s1) + wa &&
                                  u_try >= std::min(Q.s0, Q.s1) - wb && u_try <= std::max(Q.s0, Q.s1) + wb &&
                                  std::hypot(xr - ix, yr - iy) <= 2.0 * tol;
                        if (ok) {
                            s = s_try;
                            u = u_try;
                        } else if (along) {
                            // Chords along one line (a curve ending on a wall at both ends of a
                            // chord that lies on it, say) and curves that do not cross there: the
                            // chords' "crossing" is anywhere along their overlap, and its two
                            // parameters need not describe one point -- a split there would fold
                            // a stretch back on itself.  The overlap's ends are T-junctions
                            // (pass 1), which is all the arrangement needs.
                            continue;
                        } else {
                            ++napprox[th];
                        }
                        ++ncross[th];
                        part.push_back({P.curve, s, ix, iy, static_cast<double>(P.index) + al});
                        part.push_back({Q.curve, u, ix, iy, static_cast<double>(Q.index) + be});
                    }
                }
            }
        });
        for (size_t th = 0; th < parts.size(); ++th) {
            splits.insert(splits.end(), parts[th].begin(), parts[th].end());
            n_cross += ncross[th];
            n_approx += napprox[th];
        }
        // junctions are polyline vertices: split there too
        for (size_t c = 0; c < nc; ++c) {
            if (extra[c].empty()) continue;
            const double* p = L.t.data() + L.start[c];
            int64_t m = L.start[c + 1] - L.start[c];
            for (double u : extra[c]) {
                int64_t k = static_cast<int64_t>(std::lower_bound(p, p + m, u) - p);
                if (k <= 0 || k >= m - 1) continue;
                splits.push_back({static_cast<int64_t>(c), p[k], L.x[L.start[c] + k], L.y[L.start[c] + k], static_cast<double>(k)});
            }
        }
        // stretches: each curve's end points and its splits, in order along its polyline
        std::vector<int64_t> bstart(nc + 1, 0);
        for (const Split& q : splits) ++bstart[q.curve + 1];
        for (size_t c = 0; c < nc; ++c) bstart[c + 1] += bstart[c] + 2;
        std::vector<Split> bycurve(static_cast<size_t>(bstart[nc]));
        std::vector<int64_t> bpos(bstart.begin(), bstart.end() - 1);
        for (size_t c = 0; c < nc; ++c) {
            int64_t m = L.start[c + 1] - L.start[c];
            bycurve[bpos[c]++] = {static_cast<int64_t>(c), cs[c].t0, L.x[L.start[c]], L.y[L.start[c]], 0.0};
            bycurve[bpos[c]++] = {static_cast<int64_t>(c), cs[c].t1, L.x[L.start[c + 1] - 1], L.y[L.start[c + 1] - 1], static_cast<double>(m - 1)};
        }
        for (const Split& q : splits) bycurve[bpos[q.curve]++] = q;
        {
            // at most one stretch per split and curve end beyond the first; its polyline the curve's samples and two ends
            size_t most = static_cast<size_t>(bstart[nc]) - std::min(nc, static_cast<size_t>(bstart[nc]));
            out_c.reserve(most);
            out_t0.reserve(most);
            out_t1.reserve(most);
            out_p0.reserve(2 * most);
            out_p1.reserve(2 * most);
            line_t.reserve(L.t.size() + 2 * most);
            line_xy.reserve(2 * (L.t.size() + 2 * most));
            line_start.reserve(most + 1);
        }
        for (size_t c = 0; c < nc; ++c) {
            auto b0 = bycurve.begin() + bstart[c], b1 = bycurve.begin() + bstart[c + 1];
            // the end points come first and win ties (stable)
            std::stable_sort(b0, b1, [](const Split& p, const Split& q) { return p.pos < q.pos; });
            int64_t m = L.start[c + 1] - L.start[c];
            double last_t = cs[c].t0;
            for (auto it = b0; it + 1 < b1; ++it) {
                const Split& A = *it;
                const Split& B = *(it + 1);
                if (!(B.pos > A.pos) || A.pos >= static_cast<double>(m - 1)) continue;
                // parameters follow the polyline's order (roots of nearly tangent pairs may swap)
                double ta = std::max(A.t, last_t), tb = std::max(B.t, ta);
                last_t = tb;
                out_c.push_back(static_cast<int64_t>(c));
                out_t0.push_back(ta);
                out_t1.push_back(tb);
                out_p0.push_back(A.x);
                out_p0.push_back(A.y);
                out_p1.push_back(B.x);
                out_p1.push_back(B.y);
                // the stretch's polyline: its start, the curve's samples strictly between, its end
                line_xy.push_back(A.x);
                line_xy.push_back(A.y);
                line_t.push_back(ta);
                for (int64_t k = static_cast<int64_t>(std::floor(A.pos)) + 1; static_cast<double>(k) < B.pos && k < m; ++k) {
                    line_xy.push_back(L.x[L.start[c] + k]);
                    line_xy.push_back(L.y[L.start[c] + k]);
                    line_t.push_back(L.t[L.start[c] + k]);
                }
                line_xy.push_back(B.x);
                line_xy.push_back(B.y);
                line_t.push_back(tb);
                line_start.push_back(static_cast<int64_t>(line_xy.size() / 2));
            }
        }
    }
    size_t n = out_c.size(), npts = line_xy.size() / 2;
    std::vector<int64_t> counters{n_cross, n_approx, n_tee};
    return nb::make_tuple(to_numpy(std::move(out_c)), to_numpy(std::move(out_t0)), to_numpy(std::move(out_t1)),
                          to_numpy(std::move(out_p0), {n, 2}), to_numpy(std::move(out_p1), {n, 2}), to_numpy(std::move(line_xy), {npts, 2}),
                          to_numpy(std::move(line_t)), to_numpy(std::move(line_start)), to_numpy(std::move(counters)));
}

// Stage 3a: the arrangement of the stretches.
//
// Stretch k runs along curve pc[k] over parameters [t0[k], t1[k]] from point
// P0[k] to P1[k]; end points within `snap` of each other are one vertex.
// Each stretch gives two half-edges (forward 2k, backward 2k + 1); around
// each vertex they are sorted by the departure angle of their polylines
// (which meet only at vertices: a planar arrangement), which defines the face
// cycles (the face on the left of each half-edge).  Every cycle gets a probe point just left of
// its longest half-edge, at most offset_max from it and well inside the gap
// that tangent curves leave (they part like s^2 / (2 r) over a distance s).
//
// Returns (origin vertex of each half-edge (-1: dropped), its coordinates
// (2n, 2), next half-edge, cycle of each half-edge, probe points (cycles, 2),
// number of vertices).
nb::tuple area_arrangement(const Mat& cf, const IMat& ci, IVec pc, Vec pt0, Vec pt1, Mat2 P0m, Mat2 P1m, Mat2 line_m, Vec line_tv,
                           IVec line_s, double snap, double min_len, double r_min, double offset_max, double scale, double chord) {
    std::vector<Curve> cs = curves_of(cf, ci);
    size_t n = pc.shape(0);
    size_t nh = 2 * n;
    std::vector<int64_t> origin(nh, -1), next(nh, -1), cycle(nh, -1);
    std::vector<double> oxy(2 * nh, NaN), probes;
    int64_t n_vertices = 0;
    {
        nb::gil_scoped_release unlocked;
        Points P0(P0m), P1(P1m);
        const int64_t* curve = pc.data();
        const double* T0 = pt0.data();
        const double* T1 = pt1.data();
        Points LP(line_m);
        const double* LT = line_tv.data();
        const int64_t* LS = line_s.data();
        // vertices: union-find over the 2n end points, paired by a sweep in x
        auto px = [&](size_t k) { return k < n ? P0.x(k) : P1.x(k - n); };
        auto py = [&](size_t k) { return k < n ? P0.y(k) : P1.y(k - n); };
        std::vector<int64_t> parent(nh);
        for (size_t k = 0; k < nh; ++k) parent[k] = static_cast<int64_t>(k);
        auto find = [&](int64_t k) {
            while (parent[k] != k) {
                parent[k] = parent[parent[k]];
                k = parent[k];
            }
            return k;
        };
        {
            // On a hash grid of cells 2 snap across (an open-addressing table of cell ->
            // first point, points chained per cell): exact duplicates first (shared
            // vertices, shared splits: the point joins the first of them, in index
            // order), then the distinct points within snap of each other: a point's
            // partners lie in its own cell and in those on the sides of it nearer than
            // half a cell (three, about the middle nine).  The components (and their
            // roots, the smallest index of the distinct points in each) do not depend
            // on the order the pairs are found in.
            double inv = 0.5 / snap;
            size_t cap = 16;
            while (cap < 2 * nh) cap <<= 1;
            std::vector<int64_t> cell_x(cap), cell_y(cap), head(cap, -1), chain(nh, -1), pcx(nh), pcy(nh), uniq;
            uniq.reserve(nh);
            auto slot_of = [&](int64_t ix, int64_t iy) {
                uint64_t h = static_cast<uint64_t>(ix) * 0x9E3779B97F4A7C15ull ^ (static_cast<uint64_t>(iy) + 0x632BE59BD9B4E019ull) * 0xC2B2AE3D27D4EB4Full;
                h ^= h >> 29;
                size_t q = static_cast<size_t>(h) & (cap - 1);
                while (head[q] >= 0 && (cell_x[q] != ix || cell_y[q] != iy)) q = (q + 1) & (cap - 1);
                return q;
            };
            for (size_t k = 0; k < nh; ++k) {
                double x = px(k), y = py(k);
                int64_t ix = static_cast<int64_t>(std::floor(x * inv)), iy = static_cast<int64_t>(std::floor(y * inv));
                size_t q = slot_of(ix, iy);
                int64_t same = -1;
                for (int64_t b = head[q]; b >= 0; b = chain[b])
                    if (px(static_cast<size_t>(b)) == x && py(static_cast<size_t>(b)) == y) {
                        same = b;
                        break;
                    }
                if (same >= 0) {
                    parent[k] = same;
                    continue;
                }
                int64_t a = static_cast<int64_t>(k);
                pcx[a] = ix;
                pcy[a] = iy;
                cell_x[q] = ix;
                cell_y[q] = iy;
                chain[a] = head[q];
                head[q] = a;
                uniq.push_back(a);
            }
            for (int64_t a : uniq) {
                // (a margin about the middle of the cell: a partner at just snap is found whatever the rounding)
                double fx = px(a) * inv - static_cast<double>(pcx[a]), fy = py(a) * inv - static_cast<double>(pcy[a]);
                int64_t x0 = fx < 0.51 ? -1 : 0, x1 = fx > 0.49 ? 1 : 0, y0 = fy < 0.51 ? -1 : 0, y1 = fy > 0.49 ? 1 : 0;
                for (int64_t dx = x0; dx <= x1; ++dx)
                    for (int64_t dy = y0; dy <= y1; ++dy) {
                        size_t q = slot_of(pcx[a] + dx, pcy[a] + dy);
                        for (int64_t b = head[q]; b >= 0; b = chain[b]) {
                            if (b == a || !(std::hypot(px(b) - px(a), py(b) - py(a)) <= snap)) continue;
                            int64_t ra = find(a), rb = find(b);
                            if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);
                        }
                    }
            }
        }
        // A stretch is there if its polyline is (its parameters may collapse where
        // the roots of nearly tangent curves come out of order).  One whose two
        // ends are one vertex is a loop only if it is long (a conchoid closing at
        // its pole); a short one is rounding between two splits, and would tear
        // the faces about that vertex apart.
        // (plen: each polyline's length, for the probes below)
        std::vector<char> live(n, 0);
        std::vector<double> plen(n, 0.0);
        for (size_t k = 0; k < n; ++k) {
            double len = 0, far2 = 0;
            for (int64_t q = LS[k]; q + 1 < LS[k + 1]; ++q) {
                double ex = LP.x(q + 1) - LP.x(q), ey = LP.y(q + 1) - LP.y(q);
                len += std::sqrt(ex * ex + ey * ey);
                double fx = LP.x(q + 1) - P0.x(k), fy = LP.y(q + 1) - P0.y(k);
                far2 = std::max(far2, fx * fx + fy * fy);
            }
            plen[k] = len;
            live[k] = len > min_len;
            if (live[k] && find(static_cast<int64_t>(k)) == find(static_cast<int64_t>(n + k)) && far2 <= 16.0 * snap * snap) live[k] = 0;
        }
        std::vector<double> angle(nh, 0.0);
        std::vector<int64_t> vstart(nh + 1, 0);
        for (size_t k = 0; k < n; ++k) {
            if (!live[k]) continue;
            for (int d = 0; d < 2; ++d) {
                size_t h = 2 * k + d;
                int64_t root = find(static_cast<int64_t>(d == 0 ? k : n + k));
                origin[h] = root;
                oxy[2 * h] = px(static_cast<size_t>(root));
                oxy[2 * h + 1] = py(static_cast<size_t>(root));
                // departure along the stretch's polyline from the vertex point itself (the
                // ends of the stretches meeting at a vertex are only within snap of it, and
                // first segments may be short): the segment the rings will draw
                int64_t a = d == 0 ? LS[k] : LS[k + 1] - 1, b = d == 0 ? a + 1 : a - 1;
                double bx = LP.x(b), by = LP.y(b);
                // A single chord runs from vertex to vertex: its direction from the two vertex
                // points, so that stretches of different curves sharing both vertices along one
                // chord (curves equal to second order there) leave along exactly one direction
                // at both ends, and their order is mirrored (not set by their ends' rounding).
                int64_t far_root = find(static_cast<int64_t>(d == 0 ? n + k : k));
                if (LS[k + 1] - LS[k] == 2 && far_root != root) bx = px(static_cast<size_t>(far_root)), by = py(static_cast<size_t>(far_root));
                angle[h] = pmod(std::atan2(by - oxy[2 * h + 1], bx - oxy[2 * h]), TWO_PI);
                ++vstart[static_cast<size_t>(root) + 1];
            }
        }
        for (size_t v = 0; v < nh; ++v) vstart[v + 1] += vstart[v];
        std::vector<int64_t> around(static_cast<size_t>(vstart[nh])), vfill(vstart.begin(), vstart.end() - 1);
        for (size_t h = 0; h < nh; ++h)
            if (origin[h] >= 0) around[vfill[static_cast<size_t>(origin[h])]++] = static_cast<int64_t>(h);
        std::vector<int64_t> slot(nh, -1);
        std::vector<char> overlapped(n, 0);  // stretches leaving a vertex along another's polyline
        for (size_t v = 0; v < nh; ++v) {
            auto L0 = around.begin() + vstart[v], L1 = around.begin() + vstart[v + 1];
            size_t deg = static_cast<size_t>(L1 - L0);
            if (deg == 0) continue;
            ++n_vertices;
            // Counter-clockwise by departure angle (of the polylines' first segments:
            // the arrangement is that of the polylines); departures within the
            // tangent angle of each other leave along one direction.  Grouping
            // starts after a real gap, so that a group never straddles the angle cut.
            std::sort(L0, L1, [&](int64_t p, int64_t q) { return angle[p] < angle[q]; });
            size_t first = 0;
            for (size_t i = 0; i < deg; ++i) {
                double gap = i == 0 ? angle[L0[0]] + TWO_PI - angle[L0[deg - 1]] : angle[L0[i]] - angle[L0[i - 1]];
                if (gap > ATOL.tangent_angle) {
                    first = i;
                    break;
                }
            }
            std::rotate(L0, L0 + static_cast<int64_t>(first), L1);
            for (size_t i = 0; i < deg;) {
                size_t j = i + 1;
                while (j < deg && pmod(angle[L0[j]] - angle[L0[j - 1]], TWO_PI) <= ATOL.tangent_angle) ++j;
                if (j - i > 1) {
                    // Polylines leaving along one direction overlap (a parallel line
                    // lying on a wall): any order will do as long as it is mirrored at
                    // their other end, which the key (stretch for forward, minus
                    // stretch for backward) gives.
                    auto key = [](int64_t hh) { return hh % 2 == 0 ? hh / 2 : -(hh / 2) - 1; };
                    std::sort(L0 + static_cast<int64_t>(i), L0 + static_cast<int64_t>(j), [&](int64_t p, int64_t q) { return key(p) < key(q); });
                    // That order is the polylines' only: the exact curves of such stretches may
                    // lie either way round, apart by more than a probe's offset.
                    for (size_t g = i; g < j; ++g) overlapped[static_cast<size_t>(L0[g] / 2)] = 1;
                }
                i = j;
            }
            for (size_t i = 0; i < deg; ++i) slot[L0[i]] = static_cast<int64_t>(i);
        }
        // next(h): at h's end, the half-edge just clockwise of h's twin
        for (size_t h = 0; h < nh; ++h) {
            if (origin[h] < 0) continue;
            size_t tw = h ^ 1;
            size_t v = static_cast<size_t>(origin[tw]);
            int64_t deg = vstart[v + 1] - vstart[v];
            next[h] = around[vstart[v] + (slot[tw] + deg - 1) % deg];
        }
        // cycles, each with a probe point left of its longest half-edge, at a point
        // of the stretch that lies exactly on its curve: an interior sample of its
        // polyline (lines: the middle of the segment), away from the vertices
        double kappa = 1.0 / std::max(r_min, 1e-300);
        // per stretch: whether it has a point exactly on its curve to probe from
        std::vector<char> site(n, 0);
        for (size_t k = 0; k < n; ++k) {
            if (origin[2 * k] < 0) continue;
            if (cs[curve[k]].kind == LINE || LS[k + 1] - LS[k] >= 3) {
                site[k] = 1;
            } else {
                Point2 m = at(cs[curve[k]], 0.5 * (T0[k] + T1[k]));
                int64_t a = LS[k];
                site[k] = std::hypot(m.x - 0.5 * (LP.x(a) + LP.x(a + 1)), m.y - 0.5 * (LP.y(a) + LP.y(a + 1))) <= 2.0 * chord;
            }
        }
        auto polylen = [&](size_t k) { return plen[k]; };
        auto exact_site = [&](size_t k) { return site[k] != 0; };
        std::vector<int64_t> face_hs, by_len;
        // A uniform grid over the segments of the live stretches' polylines (the chords' grid,
        // ChordGrid), for the probes' clearance from every polyline, not only their face's: two
        // exact curves nearly tangent over a stretch (vertex circles of vertices
        // 2r apart, to 3e-4 m) may cross as a lens shallower than the chords' error, which the
        // polylines, depending on their samples, miss; the lens is then in no face of its own,
        // and a probe on the exact curve there lies in it (turtlebot3_world, D = 0.4916 m: a
        // hole's probe in such a lens read in, and the whole hole was lost).
        std::vector<int64_t> segs;  // the first point of each segment of a live stretch
        for (size_t k = 0; k < n; ++k)
            if (origin[2 * k] >= 0)
                for (int64_t q = LS[k]; q + 1 < LS[k + 1]; ++q) segs.push_back(q);
        ChordGrid SG;
        SG.build_boxes(segs.size(), [&](size_t i, double& x0, double& y0, double& x1, double& y1) {
            int64_t q = segs[i];
            x0 = std::min(LP.x(q), LP.x(q + 1)), y0 = std::min(LP.y(q), LP.y(q + 1));
            x1 = std::max(LP.x(q), LP.x(q + 1)), y1 = std::max(LP.y(q), LP.y(q + 1));
        });
        // The clearance of (qx, qy) from the polylines other than stretch own's, as the least
        // distance over what it needs: 4 chords' errors from the polylines of face id (two of its
        // exact curves may run closer together than their polylines say), 2 from the others
        // (their exact curves lie within one error of them); INF beyond both.
        double need_face = 4.0 * chord, need_other = 2.0 * chord;
        auto clearance_of = [&](double qx, double qy, size_t own, int64_t id) {
            double best = INF;
            int64_t o0 = LS[own], o1 = LS[own + 1] - 1;
            for (int64_t iy = SG.cy(qy - need_face); iy <= SG.cy(qy + need_face); ++iy)
                for (int64_t ix = SG.cx(qx - need_face); ix <= SG.cx(qx + need_face); ++ix) {
                    size_t c = static_cast<size_t>(iy * SG.nx + ix);
                    for (int64_t s = SG.start[c]; s < SG.start[c + 1]; ++s) {
                        int64_t q = segs[static_cast<size_t>(SG.items[static_cast<size_t>(s)])];
                        if (q >= o0 && q < o1) continue;
                        double e2 = point_segment_dist2(qx, qy, LP.x(q), LP.y(q), LP.x(q + 1), LP.y(q + 1));
                        if (!(e2 < need_face * need_face)) continue;
                        size_t kk = static_cast<size_t>(std::upper_bound(LS, LS + n + 1, q) - LS - 1);
                        bool of_face = cycle[2 * kk] == id || cycle[2 * kk + 1] == id;
                        best = std::min(best, std::sqrt(e2) / (of_face ? need_face : need_other));
                    }
                }
            return best;
        };
        for (size_t h0 = 0; h0 < nh; ++h0) {
            if (origin[h0] < 0 || cycle[h0] >= 0) continue;
            int64_t id = static_cast<int64_t>(probes.size() / 2);
            // The probe goes beside a stretch whose polyline no other shares where it can: two
            // curves drawn by one chord between the same vertices (conchoids of one pole onto
            // adjacent walls of a zigzag, 2e-5 m apart over 13 mm, on depot) are ordered by
            // their stretches, not by where the exact curves lie, and a probe beside one may
            // fall between the two, in the face on the far side.
            int64_t best = -1, shared = -1, fallback = -1;
            double best_len = -1, shared_len = -1, fallback_len = -1;
            size_t h = h0;
            face_hs.clear();
            for (size_t guard = 0; guard <= nh && cycle[h] < 0; ++guard) {
                cycle[h] = id;
                face_hs.push_back(static_cast<int64_t>(h));
                size_t k = h / 2;
                double len = polylen(k);
                if (exact_site(k) && !overlapped[k] && len > best_len) {
                    best_len = len;
                    best = static_cast<int64_t>(h);
                }
                if (exact_site(k) && len > shared_len) {
                    shared_len = len;
                    shared = static_cast<int64_t>(h);
                }
                if (len > fallback_len) {
                    fallback_len = len;
                    fallback = static_cast<int64_t>(h);
                }
                h = static_cast<size_t>(next[h]);
            }
            if (best < 0) {  // every exact site shared with another polyline
                best = shared;
                best_len = shared_len;
            }
            if (best < 0) {  // only single-chord curved stretches: their chords' middles (within the chord error)
                best = fallback;
                best_len = fallback_len;
            }
            size_t k = static_cast<size_t>(best) / 2;
            const Curve& C = cs[curve[k]];
            double x, y, dx, dy;
            int64_t a = LS[k], b = LS[k + 1];
            // the squared distance of point (qx, qy) to stretch kk's polyline
            auto dist2_polyline = [&](size_t kk, double qx, double qy) {
                double d2 = INF;
                for (int64_t r = LS[kk]; r + 1 < LS[kk + 1]; ++r) {
                    double ex = LP.x(r + 1) - LP.x(r), ey = LP.y(r + 1) - LP.y(r);
                    double L2 = ex * ex + ey * ey;
                    double f = L2 > 0 ? std::clamp(((qx - LP.x(r)) * ex + (qy - LP.y(r)) * ey) / L2, 0.0, 1.0) : 0.0;
                    double ux = LP.x(r) + f * ex - qx, uy = LP.y(r) + f * ey - qy;
                    d2 = std::min(d2, ux * ux + uy * uy);
                }
                return d2;
            };
            auto off_polyline = [&](double px_, double py_) { return std::sqrt(dist2_polyline(k, px_, py_)); };
            Point2 mid = at(C, 0.5 * (T0[k] + T1[k]));
            if (C.kind != LINE && b - a >= 3 && !(off_polyline(mid.x, mid.y) <= 2.0 * chord)) {
                // an interior sample (on the curve), the one farthest from the stretch's ends: the
                // vertices are only within the chords' error of the exact crossings, and a probe
                // beside a sample next to one may fall across the other curve there
                int64_t q = a + 1;
                double room = -1;
                for (int64_t r = a + 1; r + 1 < b; ++r) {
                    double d = std::min(std::hypot(LP.x(r) - LP.x(a), LP.y(r) - LP.y(a)), std::hypot(LP.x(r) - LP.x(b - 1), LP.y(r) - LP.y(b - 1)));
                    if (d > room) {
                        room = d;
                        q = r;
                    }
                }
                eval(C, LT[q], x, y, dx, dy);
                x = LP.x(q);
                y = LP.y(q);
            } else if (C.kind != LINE && b - a >= 3) {
                // the curve's point at mid-parameter, where the polyline says: on the curve, away from both ends
                eval(C, 0.5 * (T0[k] + T1[k]), x, y, dx, dy);
            } else if (C.kind != LINE && b - a == 2 && [&] {
                           // a single chord: the curve's point at mid-parameter, if it is where
                           // the chord says (roots of nearly tangent pairs may be off)
                           Point2 m = at(C, 0.5 * (T0[k] + T1[k]));
                           return std::hypot(m.x - 0.5 * (LP.x(a) + LP.x(a + 1)), m.y - 0.5 * (LP.y(a) + LP.y(a + 1))) <= 2.0 * chord;
                       }()) {
                eval(C, 0.5 * (T0[k] + T1[k]), x, y, dx, dy);
            } else {
                // the middle of the longest segment (exact for lines)
                int64_t q = a;
                double longest = -1;
                for (int64_t r = a; r + 1 < b; ++r) {
                    double l = std::hypot(LP.x(r + 1) - LP.x(r), LP.y(r + 1) - LP.y(r));
                    if (l > longest) {
                        longest = l;
                        q = r;
                    }
                }
                x = 0.5 * (LP.x(q) + LP.x(q + 1));
                y = 0.5 * (LP.y(q) + LP.y(q + 1));
                dx = LP.x(q + 1) - LP.x(q);
                dy = LP.y(q + 1) - LP.y(q);
            }
            // the probe beside the site (x, y) of half-edge hh, its tangent (dx, dy)
            auto beside = [&](int64_t hh, double sx, double sy, double tx, double ty, double& qx, double& qy) {
                double len = polylen(static_cast<size_t>(hh / 2)), sg = hh % 2 == 0 ? 1.0 : -1.0;
                double sp = std::hypot(tx, ty);
                double floor = ATOL.probe_floor * (std::fabs(sx) + std::fabs(sy) + scale);
                double eta = std::max(floor, std::min({offset_max, 0.05 * len, 0.01 * len * len * kappa}));
                qx = sp > 0 ? sx - sg * ty / sp * eta : sx;
                qy = sp > 0 ? sy + sg * tx / sp * eta : sy;
            };
            double prx, pry;
            beside(best, x, y, dx, dy, prx, pry);
            // Where that site is the face may be thinner than the chords' error: two of its exact
            // curves closer than its polylines say (warehouse: a sliver between a vertex circle and
            // a conchoid, pinched in the middle of its longest stretch, its probe beyond the
            // conchoid).  The probe must stand farther than that from every other polyline (its
            // face's, and others' where exact curves cross unseen: the segment grid); if it does
            // not, the face's other exact sites are tried, longest stretches first, and the one
            // standing farthest from them is kept.
            double need = 1.0;  // (clearances are in units of what they need: clearance_of)
            auto clearance = [&](double qx, double qy, int64_t own) { return clearance_of(qx, qy, static_cast<size_t>(own / 2), id); };
            double cl = clearance(prx, pry, best);
            if (cl < need) {
                by_len.assign(face_hs.begin(), face_hs.end());
                std::sort(by_len.begin(), by_len.end(), [&](int64_t p, int64_t q) {
                    double lp = polylen(static_cast<size_t>(p / 2)), lq = polylen(static_cast<size_t>(q / 2));
                    return lp != lq ? lp > lq : p < q;
                });
                size_t tried = 0;
                for (size_t i = 0; i < by_len.size() && i < 8 && cl < need; ++i) {
                    int64_t hh = by_len[i];
                    size_t kk = static_cast<size_t>(hh / 2);
                    const Curve& CC = cs[curve[kk]];
                    int64_t a2 = LS[kk], b2 = LS[kk + 1];
                    auto consider = [&](double sx, double sy, double tx, double ty) {
                        double qx, qy;
                        beside(hh, sx, sy, tx, ty, qx, qy);
                        double c = clearance(qx, qy, hh);
                        if (c > cl) cl = c, prx = qx, pry = qy;
                        ++tried;
                    };
                    // (At most eight sites per stretch, spread along it: a face that is thin along
                    // its longest stretches and wide beside a short one -- two conchoids of one pole
                    // meeting at a point, 09_symetric, D = 3.616 m +- 1 cm -- is probed where it is wide.)
                    if (CC.kind == LINE) {
                        int64_t stride = std::max<int64_t>(1, (b2 - 1 - a2 + 7) / 8);
                        for (int64_t r = a2; r + 1 < b2 && cl < need && tried < 64; r += stride)
                            consider(0.5 * (LP.x(r) + LP.x(r + 1)), 0.5 * (LP.y(r) + LP.y(r + 1)), LP.x(r + 1) - LP.x(r), LP.y(r + 1) - LP.y(r));
                    } else if (b2 - a2 >= 3) {
                        int64_t stride = std::max<int64_t>(1, (b2 - 2 - a2 + 7) / 8);
                        for (int64_t r = a2 + 1; r + 1 < b2 && cl < need && tried < 64; r += stride) {
                            double ex_, ey_, tx, ty;
                            eval(CC, LT[r], ex_, ey_, tx, ty);
                            consider(LP.x(r), LP.y(r), tx, ty);  // interior samples lie on the curve
                        }
                    }
                }
            }
            probes.push_back(prx);
            probes.push_back(pry);
        }
    }
    size_t ncyc = probes.size() / 2;
    return nb::make_tuple(to_numpy(std::move(origin)), to_numpy(std::move(oxy), {nh, 2}), to_numpy(std::move(next)), to_numpy(std::move(cycle)),
                          to_numpy(std::move(probes), {ncyc, 2}), n_vertices);
}

// Stage 3b: the region's boundary.  Half-edges with an in-cycle on their
// left and an out-cycle on their right, chained about their end vertices
// through in-faces, into closed walks; a walk that comes back to a vertex it
// has left before is cut there into simple loops (a region pinched at a
// point: two lobes, or a hole touching its exterior).  Loops have the region
// on their left: exteriors counter-clockwise, holes clockwise; made of the
// stretches' polylines.  Returns (coordinates (n, 2), ring starts, ring stretches, their
// directions (+1: increasing parameter), stretch starts per ring, the cycle
// on the region's side of each ring's first half-edge).
nb::tuple area_boundary(const Mat& cf, const IMat& ci, IVec pc, Mat2 line_m, IVec line_s, IVec origin_v, Mat2 origin_xy, IVec next_v,
                        IVec cycle_v, nb::ndarray<const bool, nb::ndim<1>, nb::c_contig, nb::device::cpu> cyc_in_v) {
    std::vector<Curve> cs = curves_of(cf, ci);
    size_t n = pc.shape(0), nh = 2 * n;
    if (origin_v.shape(0) != nh || next_v.shape(0) != nh || cycle_v.shape(0) != nh || origin_xy.shape(0) != nh)
        throw nb::value_error("area_boundary: inconsistent array lengths");
    std::vector<double> coords;
    std::vector<int64_t> ring_start{0}, ring_edges, ring_dirs, edge_start{0}, ring_cycle;
    {
        nb::gil_scoped_release unlocked;
        Points LP(line_m);
        const int64_t* LS = line_s.data();
        const int64_t* origin = origin_v.data();
        const int64_t* next = next_v.data();
        const int64_t* cycle = cycle_v.data();
        const bool* cyc_in = cyc_in_v.data();
        Points O(origin_xy);
        auto boundary = [&](size_t h) { return origin[h] >= 0 && cyc_in[cycle[h]] && !cyc_in[cycle[h ^ 1]]; };
        std::vector<char> used(nh, 0);
        auto emit = [&](const int64_t* hs, size_t count) {
            size_t before = coords.size();
            for (size_t j = 0; j < count; ++j) {
                size_t h = static_cast<size_t>(hs[j]);
                size_t k = h / 2;
                ring_edges.push_back(static_cast<int64_t>(k));
                ring_dirs.push_back(h % 2 == 0 ? 1 : -1);
                // the vertex, then the stretch's polyline up to (not including) its other end
                coords.push_back(O.x(h));
                coords.push_back(O.y(h));
                int64_t a = LS[k], b = LS[k + 1] - 1;
                if (h % 2 == 0) {
                    for (int64_t q = a + 1; q < b; ++q) {
                        coords.push_back(LP.x(q));
                        coords.push_back(LP.y(q));
                    }
                } else {
                    for (int64_t q = b - 1; q > a; --q) {
                        coords.push_back(LP.x(q));
                        coords.push_back(LP.y(q));
                    }
                }
            }
            coords.push_back(coords[before]);
            coords.push_back(coords[before + 1]);
            ring_start.push_back(static_cast<int64_t>(coords.size() / 2));
            edge_start.push_back(static_cast<int64_t>(ring_edges.size()));
            ring_cycle.push_back(cycle[hs[0]]);
        };
        std::vector<int64_t> stack;
        std::unordered_map<int64_t, size_t> on_path;  // vertex -> position in the stack of the half-edge leaving it
        for (size_t h0 = 0; h0 < nh; ++h0) {
            if (used[h0] || !boundary(h0)) continue;
            stack.clear();
            on_path.clear();
            size_t h = h0;
            for (size_t guard = 0; guard <= nh; ++guard) {
                used[h] = 1;
                int64_t o = origin[h];
                auto it = on_path.find(o);
                if (it != on_path.end()) {
                    size_t j = it->second;
                    emit(stack.data() + j, stack.size() - j);
                    for (size_t q = j; q < stack.size(); ++q) on_path.erase(origin[stack[q]]);
                    stack.resize(j);
                }
                on_path[o] = stack.size();
                stack.push_back(static_cast<int64_t>(h));
                // the next boundary half-edge: turn about the end vertex through in-faces
                size_t nb_ = static_cast<size_t>(next[h]);
                for (size_t g2 = 0; g2 <= nh && !boundary(nb_); ++g2) nb_ = static_cast<size_t>(next[nb_ ^ 1]);
                h = nb_;
                if (h == h0 || used[h]) break;
            }
            if (!stack.empty()) emit(stack.data(), stack.size());
        }
    }
    size_t npts = coords.size() / 2;
    return nb::make_tuple(to_numpy(std::move(coords), {npts, 2}), to_numpy(std::move(ring_start)), to_numpy(std::move(ring_edges)),
                          to_numpy(std::move(ring_dirs)), to_numpy(std::move(edge_start)), to_numpy(std::move(ring_cycle)));
}

// Curves cut into the pieces that a clipping function keeps: source curve
// and parameter range of each (by curve, then along it), and the known
// junctions renumbered to the pieces that hold them (dropped if none does).
struct Pieces {
    std::vector<int64_t> src, kc;
    std::vector<double> t0, t1, kt;
    template <typename F>
    void build(const std::vector<Curve>& cs, const IVec& known_c, const Vec& known_t, F clip) {
        std::vector<int64_t> start{0};
        std::vector<std::pair<double, double>> kept;
        for (size_t k = 0; k < cs.size(); ++k) {
            kept.clear();
            clip(cs[k], kept);
            for (auto [a, b] : kept) {
                src.push_back(static_cast<int64_t>(k));
                t0.push_back(a);
                t1.push_back(b);
            }
            start.push_back(static_cast<int64_t>(src.size()));
        }
        for (int64_t j = 0; j < len(known_c); ++j) {
            int64_t c = known_c.data()[j];
            double t = known_t.data()[j];
            for (int64_t q = start[c]; q < start[c + 1]; ++q)
                if (t > t0[q] && t < t1[q]) {
                    kc.push_back(q);
                    kt.push_back(t);
                    break;
                }
        }
    }
};

// Stage 1a: the curves without the arcs of vertex circles where a crossing
// only passes from one edge to the next (prune_circle: inside the region,
// never boundary).  Returns the kept pieces (source curve, t0, t1) and the
// known junctions renumbered to them (curve, t).
nb::tuple area_prune(const MapArgs& A, const Mat& cf, const IMat& ci, IVec known_c, Vec known_t, double margin) {
    std::vector<Curve> cs = curves_of(cf, ci);
    int64_t nk = len(known_c);
    require(len(known_t) == nk && indices_in(known_c.data(), nk, 0, static_cast<int64_t>(cs.size())), "area_prune: bad known junctions");
    require(margin >= 0, "area_prune: the margin must not be negative");
    Map M = A.view();
    Pieces P;
    {
        nb::gil_scoped_release unlocked;
        // prune_circle's argument needs the walls beside the vertex seen on both sides of the
        // circle; a pole that hides part of one of them from positions at the reading's distance
        // has a conchoid onto that wall, and where that conchoid crosses the circle the circle is
        // boundary (willow turned 45 deg far out, D = 12.829 m +- 1 cm: a 0.7 mm piece of the
        // circle about vertex 3644 between an in-face and an out-face, beside the conchoid of
        // pole 4712 onto wall 3643, was pruned, and the two faces merged).  The circles of
        // vertices whose walls carry a conchoid are kept whole.
        std::vector<char> hidden(static_cast<size_t>(M.m), 0);
        for (const Curve& C : cs)
            if (C.kind == CONCHOID && C.edge >= 0 && C.edge < M.m) hidden[static_cast<size_t>(C.edge)] = 1;
        P.build(cs, known_c, known_t, [&](const Curve& C, std::vector<std::pair<double, double>>& kept) {
            if (C.kind == CIRCLE && C.vertex >= 0 && C.vertex < M.m && (hidden[static_cast<size_t>(C.vertex)] || hidden[static_cast<size_t>(M.prev[C.vertex])])) {
                kept.push_back({C.t0, C.t1});
                return;
            }
            prune_circle(M, C, margin, kept);
        });
    }
    return nb::make_tuple(to_numpy(std::move(P.src)), to_numpy(std::move(P.t0)), to_numpy(std::move(P.t1)), to_numpy(std::move(P.kc)),
                          to_numpy(std::move(P.kt)));
}

void bind_areas(nb::module_& m) {
    using namespace nb::literals;
    nb::class_<MapArgs>(m, "AreaMap")
        .def(
            "__init__",
            [](MapArgs* self, Mat2 a, Mat2 b, Mat2 n, IVec prev, IVec next, const EdgeGrid& grid, double scale) {
                int64_t m = rows(a);
                require(rows(b) == m && rows(n) == m && len(prev) == m && len(next) == m, "AreaMap: inconsistent array lengths");
                require(grid.n_edges == m, "AreaMap: the grid is not of these edges");
                require(indices_in(prev.data(), m, 0, m) && indices_in(next.data(), m, 0, m), "AreaMap: ring neighbours out of range");
                double big = 0.0;  // the largest coordinate
                for (int64_t k = 0; k < m; ++k) big = std::max({big, std::fabs(a(k, 0)), std::fabs(a(k, 1))});
                double slack = ATOL.direction_ulps * std::numeric_limits<double>::epsilon() * (big + scale);
                new (self) MapArgs{a, b, n, prev, next, &grid, scale, slack};
            },
            "a"_a, "b"_a, "n"_a, "prev"_a, "next"_a, "grid"_a, "scale"_a, nb::keep_alive<1, 7>(),
            "A workspace as the area kernels read it (edge ends, free normals, ring neighbours, its EdgeGrid).");
    m.def("area_curves", &area_curves, "map"_a, "r_lo"_a, "r_hi"_a, "lo"_a, "hi"_a, "min_len"_a,
          "Candidate boundary curves of the edges lo..hi and the vertices at their starts: (float table, int table, split curve, split t).");
    m.def("area_prune", &area_prune, "map"_a, "cf"_a, "ci"_a, "known_c"_a, "known_t"_a, "margin"_a,
          "The curves without the arcs of vertex circles where a crossing passes from one edge to the next (never boundary): "
          "(piece source curve, t0, t1, known junction piece, t).");
    m.def("area_splits", &area_splits, "cf"_a, "ci"_a, "known_c"_a, "known_t"_a, "tol"_a, "snap"_a, "newton"_a, "threads"_a = 1,
          "The curves cut at their crossings and T-junctions: stretches (curve, t0, t1, p0, p1), their polylines (points, starts) "
          "and counters.");
    m.def("area_arrangement", &area_arrangement, "cf"_a, "ci"_a, "curve"_a, "t0"_a, "t1"_a, "p0"_a, "p1"_a, "lines"_a, "line_t"_a, "line_starts"_a,
          "snap"_a,
          "min_len"_a, "r_min"_a,
          "offset_max"_a, "scale"_a, "chord"_a,
          "The stretches' arrangement: (origin vertex per half-edge, its coordinates, next half-edge, cycle, probe point per cycle, "
          "vertex count).");
    m.def("area_boundary", &area_boundary, "cf"_a, "ci"_a, "curve"_a, "lines"_a, "line_starts"_a, "origin"_a, "origin_xy"_a, "next"_a,
          "cycle"_a, "cycle_in"_a,
          "The region's boundary as simple rings: (coordinates, ring starts, ring stretches, directions, stretch starts, cycle per ring).");
    m.def(
        "area_configure",
        [](double ray_param, double tangent_angle, double probe_floor, double direction_ulps) {
            ATOL = AreaTolerances{ray_param, tangent_angle, probe_floor, direction_ulps};
        },
        "ray_param"_a, "tangent_angle"_a, "probe_floor"_a, "direction_ulps"_a, "Set the area kernels' tolerances (from rangeloc.tolerance; called at import).");
    m.def(
        "area_member",
        [](const MapArgs& A, Mat2 points, double r_lo, double r_hi) {
            Map M = A.view();
            size_t n = points.shape(0);
            std::vector<int64_t> in(n, 0), edge(n, -1);
            std::vector<double> hit(2 * n, NaN);
            {
                nb::gil_scoped_release unlocked;
                Scratch S(M.m);
                Points P(points);
                for (size_t k = 0; k < n; ++k) {
                    Member r = member(M, A.next.data(), P.x(k), P.y(k), r_lo, r_hi, S);
                    in[k] = r.in;
                    edge[k] = r.edge;
                    hit[2 * k] = r.qx;
                    hit[2 * k + 1] = r.qy;
                }
            }
            return nb::make_tuple(to_numpy(std::move(in)), to_numpy(std::move(hit), {n, 2}), to_numpy(std::move(edge)));
        },
        "map"_a, "points"_a, "r_lo"_a, "r_hi"_a,
        "Whether a wall point at a distance in [r_lo, r_hi] is visible from each point: (in, hit point, hit edge).");
    m.def(
        "area_visibility",
        [](const MapArgs& A, double x, double y, double R) {
            Map M = A.view();
            std::vector<Piece> pieces;
            {
                nb::gil_scoped_release unlocked;
                Scratch S(M.m);
                visibility(M, x, y, R, 0.0, TWO_PI, -1, -1, S, pieces);
            }
            std::vector<double> ang;
            std::vector<int64_t> edge;
            for (const Piece& p : pieces) {
                ang.push_back(p.a0);
                ang.push_back(p.a1);
                edge.push_back(p.e);
            }
            size_t n = pieces.size();
            return nb::make_tuple(to_numpy(std::move(ang), {n, 2}), to_numpy(std::move(edge)));
        },
        "map"_a, "x"_a, "y"_a, "radius"_a,
        "Visibility of a point within a radius: angular pieces [a0, a1] (radians, increasing from 0 to 2 pi) and the wall hit "
        "first along them (-1: no wall within the radius).");
}

}  // namespace rangeloc
