// Step 4 of the solver (rangeloc.hazmat.blocking): the parts of each
// candidate piece where no edge blocks any beam.
#include "forms.hpp"
#include "grid.hpp"
#include "roots.hpp"

namespace rangeloc {

// A blocked (or kept) interval of a piece's parameter.
struct Run {
    double lo, hi;
};

// Whether the open segment (o, h) meets the closed segment [q1, q2].
//
// The hit end absorbs rounding: an intersection within ray_param (relative)
// of h, or a blocker passing within rounding of h, does not count, so a ray's
// own wall, and walls meeting it at the hit point, never block it.  The
// origin end does not: a blocker within the same distance of o means o is on
// a wall, not in free space, and blocks.  "Rounding" is ray_param of the
// ray's length or TOL.end_ulps of the end points' magnitude, whichever is
// larger (short rays far from the origin, grazing incidence); the magnitude
// is that of their coordinates or ends_scale, the size of the terms they were
// computed from (form_scale: a nearly flat ellipse's centre and axes reach
// millions of metres for poses a few metres from the origin).  A blocker
// collinear with the ray (within collinear, relative) blocks when it overlaps
// the ray's interior.
RL_INLINE bool segment_blocks(double ox, double oy, double hx, double hy, double q1x, double q1y, double q2x, double q2y, double ray_param,
                           double collinear, double ends_scale = 0.0) {
    double dx = hx - ox, dy = hy - oy;
    double ex = q2x - q1x, ey = q2y - q1y;
    double denom = dx * ey - dy * ex;
    double wx = q1x - ox, wy = q1y - oy;
    double dd = std::max(dx * dx + dy * dy, 1e-300);
    double sd = std::sqrt(dd);
    double near = std::max(ray_param * sd, TOL.end_ulps * std::max({std::fabs(ox), std::fabs(oy), std::fabs(hx), std::fabs(hy), ends_scale}));
    // Most edges tested lie wholly on one side of the ray's line, far from it:
    // none of the three tests below can then pass (each needs an end point, or
    // the lines' crossing within ray_param of the edge's ends, within about
    // reach of the line).  Twice the reach absorbs the rounding of both
    // computations.
    double c1 = wx * dy - wy * dx;
    double c2 = (q2x - ox) * dy - (q2y - oy) * dx;
    double reach = std::max({near, ray_param * (std::fabs(ex) + std::fabs(ey)),
                             collinear * (std::fabs(wx) + std::fabs(wy) + std::fabs(ex) + std::fabs(ey) + sd)});
    if (c1 * c2 > 0.0 && std::min(std::fabs(c1), std::fabs(c2)) > 2.0 * reach * sd) return false;
    double near2 = near * near;
    if (point_segment_dist2(ox, oy, q1x, q1y, q2x, q2y) <= near2) return true;
    if (denom != 0) {
        double u = (wx * ey - wy * ex) / denom;  // along (o, h)
        double s = (wx * dy - wy * dx) / denom;  // along [q1, q2]
        if (u > ray_param && u < 1 - ray_param && s >= -ray_param && s <= 1 + ray_param) {
            if (point_segment_dist2(hx, hy, q1x, q1y, q2x, q2y) > near2) return true;
        }
    }
    if (std::fabs(c1) <= collinear * sd * (std::sqrt(wx * wx + wy * wy) + sd) &&
        std::fabs(denom) <= collinear * sd * std::sqrt(ex * ex + ey * ey)) {
        double t1 = (wx * dx + wy * dy) / dd;
        double t2 = ((q2x - ox) * dx + (q2y - oy) * dy) / dd;
        if (std::max(t1, t2) > ray_param && std::min(t1, t2) < 1 - ray_param) return true;
    }
    return false;
}

// The size of the terms a beam's end points are computed from over an arc
// piece: F0 + cos t F1 + sin t F2 rounds like its largest coordinate sum
// (segments' points are of the coordinates' own size: 0).
RL_INLINE double form_scale(bool periodic, const Form& O, const Form& H) {
    if (!periodic) return 0.0;
    double s = 0.0;
    for (const Form* F : {&O, &H}) {
        const Form& f = *F;
        s = std::max({s, std::fabs(f[0]) + std::fabs(f[2]) + std::fabs(f[4]), std::fabs(f[1]) + std::fabs(f[3]) + std::fabs(f[5])});
    }
    return s;
}

// Exact (min, max) of A cos d + B sin d over |d| <= h (ch, sh: cos h, sin h; h < pi / 2).
// Extremes are at the ends, or at the one critical point atan(B / A) if it
// lies inside: |B| cos h < |A| sin h; there the value is +-hypot(A, B).
RL_INLINE std::pair<double, double> sin_range(double A, double B, double ch, double sh) {
    double v1 = A * ch - B * sh;
    double v2 = A * ch + B * sh;
    double mn = std::min(v1, v2);
    double mx = std::max(v1, v2);
    if (std::fabs(B) * ch < std::fabs(A) * sh) {
        double r = std::sqrt(A * A + B * B);
        if (A > 0)
            mx = r;
        else
            mn = -r;
    }
    return {mn, mx};
}

// Exact (min, max) over the piece [lo, hi] of w . F.  Arcs: about the
// midpoint m (cm, sm: its cos and sin; ch, sh: those of the half-width
// h < pi / 2), a cos t + b sin t = A cos d + B sin d, d = t - m.
RL_INLINE std::pair<double, double> dot_extent(bool periodic, const Form& F, double wx, double wy, double lo, double hi, double cm,
                                                   double sm, double ch, double sh) {
    if (periodic) {
        double a = F[2] * wx + F[3] * wy, b = F[4] * wx + F[5] * wy;
        double c = F[0] * wx + F[1] * wy;
        auto [mn, mx] = sin_range(a * cm + b * sm, b * cm - a * sm, ch, sh);
        return {mn + c, mx + c};
    }
    double va = (F[0] + F[2] * lo) * wx + (F[1] + F[3] * lo) * wy;
    double vb = (F[0] + F[2] * hi) * wx + (F[1] + F[3] * hi) * wy;
    return {std::min(va, vb), std::max(va, vb)};
}

// Whether n . F(theta) - c (degree 1) provably has no root on [m - h, m + h].
// Taylor with |f''| <= |a| + |b| (cm, sm: cos and sin of m).
RL_INLINE bool line_free(const Form& F, double enx, double eny, double ec, double h, double cm, double sm) {
    double la = F[2] * enx + F[3] * eny, lb = F[4] * enx + F[5] * eny, lc = (F[0] * enx + F[1] * eny) - ec;
    double fm = la * cm + lb * sm + lc;
    double dm = -la * sm + lb * cm;
    return std::fabs(fm) - std::fabs(dm) * h - 0.5 * (std::fabs(la) + std::fabs(lb)) * h * h > 0;
}

// Degree-2 coefficients of cross(H - O, q - O): vertex q on the beam's line.
RL_INLINE std::array<double, 5> vertex_form(const Form& O, const Form& H, double qx, double qy) {
    double r1x = H[2] - O[2], r1y = H[3] - O[3];
    double r2x = H[4] - O[4], r2y = H[5] - O[5];
    double c2x = qx - O[0], c2y = qy - O[1];
    double u2x = -O[2], u2y = -O[3];
    double v2x = -O[4], v2y = -O[5];
    double uu = cross(r1x, r1y, u2x, u2y);
    double vv = cross(r2x, r2y, v2x, v2y);
    double k0 = 0.5 * (uu + vv);
    double kc1 = cross(r1x, r1y, c2x, c2y);
    double ks1 = cross(r2x, r2y, c2x, c2y);
    double kc2 = 0.5 * (uu - vv);
    double ks2 = 0.5 * (cross(r1x, r1y, v2x, v2y) + cross(r2x, r2y, u2x, u2y));
    return {k0, kc1, ks1, kc2, ks2};
}

// An edge [a, b] on the line n . x = c.
struct Edge {
    double ax, ay, bx, by, enx, eny, ec;
};

// Whether none of the four events can fall in the arc piece [lo, hi] (cm, sm:
// cos, sin of its midpoint).  Then the blocking status is that at mid-piece
// throughout, and blocked_runs would find no break point: a shortcut.
static inline bool arc_events_free(const Form& O, const Form& H, double lo, double hi, double cm, double sm, const Edge& e, double min_piece,
                                   double rounding) {
    double h = 0.5 * (hi - lo);
    if (!line_free(O, e.enx, e.eny, e.ec, h, cm, sm) || !line_free(H, e.enx, e.eny, e.ec, h, cm, sm)) return false;
    auto k = vertex_form(O, H, e.ax, e.ay);
    if (!quadratic_free(k[0], k[1], k[2], k[3], k[4], h, cm, sm, min_piece, rounding)) return false;
    k = vertex_form(O, H, e.bx, e.by);
    return quadratic_free(k[0], k[1], k[2], k[3], k[4], h, cm, sm, min_piece, rounding);
}

// Exact intervals of [lo, hi] where the segment (O, H) is blocked by edge e, appended to out.
//
// The blocking status can change only at the four orientation events: a or b
// on the beam's line (degree 2 in theta for arcs), O or H on the edge's line
// (degree 1); linear in s for segments.  The events split the piece, the
// exact test at each piece's midpoint decides, and blocked pieces merge into
// runs (pieces shorter than TOL.min_piece carry no status and never split a
// run).  (tcm, tsm): cos and sin of the midpoint (arcs).  scr: the root
// searches' scratch (its row out holds the break points).  scale:
// form_scale(periodic, O, H), computed once per beam by the callers.
static void blocked_runs(bool periodic, const Form& O, const Form& H, double scale, double lo, double hi, double tcm, double tsm,
                         const Edge& e, RootScratch& scr, std::vector<Run>& out) {
    const double min_piece = TOL.min_piece;
    const int64_t cap = EVENT_CAP + 1;  // one place left for hi
    int64_t nb = 1;
    double* bp = scr.out;
    bp[0] = lo;
    if (periodic) {
        // O and H on the edge's line: n . F(theta) - c, degree 1.
        double h_span = 0.5 * (hi - lo);
        for (const Form* F : {&O, &H}) {
            // Proven exclusion first: no root in [lo, hi].
            if (line_free(*F, e.enx, e.eny, e.ec, h_span, tcm, tsm)) continue;
            const Form& f = *F;
            double la = f[2] * e.enx + f[3] * e.eny, lb = f[4] * e.enx + f[5] * e.eny, lc = (f[0] * e.enx + f[1] * e.eny) - e.ec;
            auto [x1, x2] = linear_roots(la, lb, lc, TOL.tangent);
            for (double x : {x1, x2}) {
                x = lo + pmod(x - lo, TWO_PI);
                if (x > lo && x < hi && nb < cap) bp[nb++] = x;
            }
        }
        // a or b on the beam's line: cross(H - O, q - O), degree 2.
        for (int v = 0; v < 2; ++v) {
            auto k = vertex_form(O, H, v == 0 ? e.ax : e.bx, v == 0 ? e.ay : e.by);
            if (quadratic_free(k[0], k[1], k[2], k[3], k[4], h_span, tcm, tsm, min_piece, TOL.rounding)) continue;
            int64_t n0 = nb;
            nb = isolate_quadratic(k[0], k[1], k[2], k[3], k[4], lo, hi, tcm, tsm, min_piece, TOL.rounding, scr, nb, cap);
            // Keep only roots strictly inside (lo, hi), like every other event.
            int64_t w = n0;
            for (int64_t s = n0; s < std::min(nb, cap); ++s) {
                if (bp[s] > lo && bp[s] < hi) bp[w++] = bp[s];
            }
            nb = w;
        }
    } else {
        double o0x = O[0], o0y = O[1], h0x = H[0], h0y = H[1], tx = O[2], ty = O[3];
        double rx = h0x - o0x, ry = h0y - o0y;
        double den = cross(rx, ry, tx, ty);
        double nt = e.enx * tx + e.eny * ty;
        double ev[4] = {
            cross(rx, ry, e.ax - o0x, e.ay - o0y) / den,
            cross(rx, ry, e.bx - o0x, e.by - o0y) / den,
            (e.ec - (e.enx * o0x + e.eny * o0y)) / nt,
            (e.ec - (e.enx * h0x + e.eny * h0y)) / nt,
        };
        for (double x : ev) {
            if (std::isfinite(x) && x > lo && x < hi && nb < cap) bp[nb++] = x;
        }
    }
    bp[nb++] = hi;
    insertion_sort(bp, nb);
    bool in_run = false;
    double run_lo = 0.0, run_hi = 0.0;
    for (int64_t s = 0; s < nb - 1; ++s) {
        double l = bp[s], h = bp[s + 1];
        if (!(h - l > min_piece)) continue;
        double mid = 0.5 * (l + h);
        double cm = 0.0, sm = 0.0;
        if (periodic) {
            if (l == lo && h == hi) {
                cm = tcm;
                sm = tsm;
            } else {
                cm = std::cos(mid);
                sm = std::sin(mid);
            }
        }
        auto [ox, oy] = form_at(periodic, O, mid, cm, sm);
        auto [hx, hy] = form_at(periodic, H, mid, cm, sm);
        if (segment_blocks(ox, oy, hx, hy, e.ax, e.ay, e.bx, e.by, TOL.ray_param, TOL.collinear, scale)) {
            if (!in_run) {
                run_lo = l;
                in_run = true;
            }
            run_hi = h;
        } else if (in_run) {
            in_run = false;
            out.push_back({run_lo, run_hi});
        }
    }
    if (in_run) out.push_back({run_lo, run_hi});
}

// A piece's oriented box (axis e = (ex, ey), normal (-ey, ex); extents U, V)
// and the axis-aligned boxes of its origin's and hit point's paths.
struct PieceBox {
    double ex, ey, U0, U1, V0, V1;
    double ox0, ox1, oy0, oy1;
    double hx0, hx1, hy0, hy1;
};

// Edge [A, B] against a piece's oriented box: 0 misses it, 1 meets it but
// cannot change its blocking status, 2 may change status.
//
// Separating axes of a segment and a box: the box axes, then the segment's
// normal (within the margin).  The status can change only if a vertex is in
// the box or the edge (grown by the margin) meets the origin's or the hit
// point's path box.
RL_INLINE int classify(double Ax, double Ay, double Bx, double By, const PieceBox& q, double margin) {
    double ex = q.ex, ey = q.ey, nx_ = -ey, ny_ = ex;
    double ua = Ax * ex + Ay * ey;
    double va = Ax * nx_ + Ay * ny_;
    double ub = Bx * ex + By * ey;
    double vb = Bx * nx_ + By * ny_;
    if (!(std::max(ua, ub) >= q.U0 && std::min(ua, ub) <= q.U1 && std::max(va, vb) >= q.V0 && std::min(va, vb) <= q.V1)) return 0;
    double nsx = -(By - Ay), nsy = Bx - Ax;
    double pa = nsx * ex + nsy * ey;
    double pb = nsx * nx_ + nsy * ny_;
    double lo_c = std::min(q.U0 * pa, q.U1 * pa) + std::min(q.V0 * pb, q.V1 * pb);
    double hi_c = std::max(q.U0 * pa, q.U1 * pa) + std::max(q.V0 * pb, q.V1 * pb);
    double line = nsx * Ax + nsy * Ay;
    double slack = margin * std::sqrt(nsx * nsx + nsy * nsy);
    if (!(line >= lo_c - slack && line <= hi_c + slack)) return 0;
    if (ua >= q.U0 && ua <= q.U1 && va >= q.V0 && va <= q.V1) return 2;
    if (ub >= q.U0 && ub <= q.U1 && vb >= q.V0 && vb <= q.V1) return 2;
    double sx0 = std::min(Ax, Bx) - margin, sx1 = std::max(Ax, Bx) + margin;
    double sy0 = std::min(Ay, By) - margin, sy1 = std::max(Ay, By) + margin;
    if (sx1 >= q.ox0 && sx0 <= q.ox1 && sy1 >= q.oy0 && sy0 <= q.oy1) return 2;
    if (sx1 >= q.hx0 && sx0 <= q.hx1 && sy1 >= q.hy0 && sy0 <= q.hy1) return 2;
    return 1;
}

// Edges listed in the grid cells that the convex quadrilateral (px, py)
// meets, each once, written to out (room for one per edge, which the
// deduplication never exceeds); returns their count.
//
// Row by row of cells, the quadrilateral's x extent within the row's band
// (the bands overlap a little, so that rounding loses nothing) gives the
// cells to visit.  seen (one slot per edge) and stamp (unique per query)
// deduplicate.
static inline int64_t query_polygon(const double* px, const double* py, GridView g, int64_t* seen, int64_t stamp, int64_t* out) {
    const double size = g.size;
    double ymin = std::min({py[0], py[1], py[2], py[3]});
    double ymax = std::max({py[0], py[1], py[2], py[3]});
    int64_t iy0 = g.row(ymin), iy1 = g.row(ymax);
    double tiny = 1e-9 * size;
    int64_t cnt = 0;
    for (int64_t iy = iy0; iy <= iy1; ++iy) {
        double yb0 = iy == 0 ? -INF : g.y0 + iy * size - tiny;
        double yb1 = iy == g.ny - 1 ? INF : g.y0 + (iy + 1) * size + tiny;
        double xmin = INF, xmax = -INF;
        for (int s = 0; s < 4; ++s) {
            double x1 = px[s], y1 = py[s];
            double x2 = px[(s + 1) % 4], y2 = py[(s + 1) % 4];
            double ylo = std::min(y1, y2), yhi = std::max(y1, y2);
            if (yhi < yb0 || ylo > yb1) continue;
            double xa, xb;
            if (ylo == yhi) {
                xa = x1;
                xb = x2;
            } else {
                double slope = (x2 - x1) / (y2 - y1);
                xa = x1 + (std::max(ylo, yb0) - y1) * slope;
                xb = x1 + (std::min(yhi, yb1) - y1) * slope;
            }
            xmin = std::min({xmin, xa, xb});
            xmax = std::max({xmax, xa, xb});
        }
        if (xmin > xmax) continue;
        int64_t ix0 = g.col(xmin - tiny), ix1 = g.col(xmax + tiny);
        for (int64_t ix = ix0; ix <= ix1; ++ix) {
            int64_t c = iy * g.nx + ix;
            for (int64_t s = g.start[c], s_end = g.start[c + 1]; s < s_end; ++s) {
                int64_t e = g.items[s];
                if (seen[e] != stamp) {
                    seen[e] = stamp;
                    out[cnt++] = e;
                }
            }
        }
    }
    return cnt;
}

// The edges blocking the ray (O, H) at mid-piece, from the grid cells along it.
//
// Cells meeting the ray grown by pad (in x and y) are visited from the
// origin's end on, so that the usual blocker, near the origin, ends the scan
// early.  box: the piece's box and path boxes for classify.  Returns -2 if an
// edge that cannot change status blocks (the piece is dead), else the first
// status-changing edge that blocks, or -1.
static inline int64_t scan_mid_ray(double omx, double omy, double hmx, double hmy, double pad, GridView g, int64_t* seen, int64_t stamp,
                                   Points ea, Points eb, const PieceBox& box, double margin, double ray_param, double collinear,
                                   double ends_scale) {
    int64_t iy0 = g.row(std::min(omy, hmy) - pad);
    int64_t iy1 = g.row(std::max(omy, hmy) + pad);
    bool up = hmy >= omy;
    bool right = hmx >= omx;
    int64_t first = -1;
    for (int64_t r = 0; r < iy1 - iy0 + 1; ++r) {
        int64_t iy = up ? iy0 + r : iy1 - r;
        auto [ix0, ix1] = g.row_cells(omx, omy, hmx, hmy, pad, iy);
        for (int64_t q = 0; q < ix1 - ix0 + 1; ++q) {
            int64_t c = iy * g.nx + (right ? ix0 + q : ix1 - q);
            for (int64_t s = g.start[c], s_end = g.start[c + 1]; s < s_end; ++s) {
                int64_t e = g.items[s];
                if (seen[e] == stamp) continue;
                seen[e] = stamp;
                double Ax = ea.x(e), Ay = ea.y(e), Bx = eb.x(e), By = eb.y(e);
                if (!segment_blocks(omx, omy, hmx, hmy, Ax, Ay, Bx, By, ray_param, collinear, ends_scale)) continue;
                int state = classify(Ax, Ay, Bx, By, box, margin);
                if (state == 1) return -2;
                if (state == 2 && first < 0) first = e;
            }
        }
    }
    return first;
}

// Whether edge [a, b] lies behind the line n . x = c of the wall a ray hits, so that it cannot block the ray.
//
// The open ray reaches its wall from the free side (n . x > c), so an edge in
// the closed half-plane behind the line can meet it only at the hit point,
// which never blocks.  Rounding: the end points' heights n . x - c are known
// within rho; the shortcut needs them below rho and the ray's clearance (its
// height at parameter 1 - RAY_PARAM, less than zero if unknown) above twice
// rho, so that any crossing of a wrongly classified edge would lie within
// RAY_PARAM of the hit point, where segment_blocks does not count it.
RL_INLINE bool behind_hit_line(double wnx, double wny, double wc, double clearance, double ax, double ay, double bx, double by,
                                   double rounding) {
    if (clearance <= 0.0) return false;
    double rho = 8.0 * rounding * (std::fabs(ax) + std::fabs(ay) + std::fabs(bx) + std::fabs(by) + std::fabs(wc));
    if (clearance < 2.0 * rho) return false;
    return wnx * ax + wny * ay - wc <= rho && wnx * bx + wny * by - wc <= rho;
}

// Shell sort of runs by lo, in place (pieces hold few intervals; the same
// sequence of moves as the numba kernel's).
static void sort_runs(Run* x, int64_t n) {
    int64_t gap = 1;
    while (gap < n / 3) gap = 3 * gap + 1;
    while (gap >= 1) {
        for (int64_t s = gap; s < n; ++s) {
            Run v = x[s];
            int64_t t = s;
            while (t >= gap && x[t - gap].lo > v.lo) {
                x[t] = x[t - gap];
                t -= gap;
            }
            x[t] = v;
        }
        gap /= 3;
    }
}

// The workspace's edges as the blocking stage reads them.
struct EdgeSet {
    Points a, b, n;
    const double* c;
    Edge at(int64_t e) const { return {a.x(e), a.y(e), b.x(e), b.y(e), n.x(e), n.y(e), c[e]}; }
};

// The pieces and beams of one blocking call.
struct Pieces {
    bool periodic;
    const double* geo;        // (m, 6)
    const double* lo;         // (m,)
    const double* hi;         // (m,)
    const int64_t* hit_edges; // (m, K): the wall each beam hits, -1 if not known
    int64_t m, K;
    const double* s_body;     // (K, 2)
    const double* g_body;     // (K, 2)
    const double* angles;     // (K,)
    const int64_t* beams;     // the beams to check
    int64_t n_beams;
};

struct Kept {
    std::vector<int64_t> row;
    std::vector<double> lo, hi;
    int64_t n_cand = 0, n_event = 0, n_sub = 0;
};

// The parts of each piece where no edge blocks any of the beams.
//
// Arc pieces are cut into sub-pieces no longer than max_span radians.  Per
// sub-piece and beam: the rays sweep a region inside an oriented box aligned
// with the ray at mid-piece (exact extents of the swept origin and hit paths,
// grown by margin); only edges meeting the box (exact separating axis test)
// can block.  An edge can change its blocking status only where one of its
// vertices crosses the ray (the vertex must be in the box) or where the ray's
// origin or hit point crosses the edge (the edge must meet that end point's
// path box).  So:
//
// 1. every candidate edge is tested once, at mid-piece;
// 2. a piece blocked there by an edge that cannot change status, or by the
//    first status-changing edge that blocks there if its exactly computed
//    blocked intervals cover the piece (within TOL.cover of its span), is
//    dead;
// 3. the other pieces get the exact blocked intervals of all their
//    status-changing edges, and keep what no edge blocks (parts longer than
//    TOL.min_piece).
//
// Edges behind the line of the wall a beam hits (hit_edges[p, k], -1 if not
// known) never block it, and need no blocked intervals: the open ray reaches
// that wall from its free side, so it lies strictly in front of the line.
// The shortcut is taken when the ray's incidence over the piece keeps every
// point of the ray but its last RAY_PARAM further from the line than the
// rounding of the edge's end points' heights (see behind_hit_line).
//
// Kept intervals come sorted by row then lo (parts of one piece that touch,
// within 10 TOL.min_piece, are joined), with the counts of candidate rows,
// event rows and sub-pieces.
static void trim_blocked(const Pieces& P, double max_span, const EdgeSet& E, GridView g, double margin, Kept& out) {
    const bool periodic = P.periodic;
    const double min_piece = TOL.min_piece, ray_param = TOL.ray_param, collinear = TOL.collinear, rounding = TOL.rounding;
    const int64_t n_edges = E.a.n, nbm = P.n_beams;
    std::vector<int64_t> seen(static_cast<size_t>(n_edges), -1);
    int64_t stamp = 0;
    // Each edge is a candidate at most once per beam.
    std::vector<int64_t> cand(static_cast<size_t>(n_edges) + 1);
    std::vector<std::pair<int64_t, int64_t>> dyn;  // (beam slot, edge) of status-changing edges
    std::vector<Form> fO(static_cast<size_t>(nbm)), fH(static_cast<size_t>(nbm));
    std::vector<PieceBox> boxes(static_cast<size_t>(nbm));
    std::vector<double> scale(static_cast<size_t>(nbm));  // form_scale of each beam's forms
    // Per beam: the hit wall's line (n, c) and the clearance of the ray from it.
    std::vector<std::array<double, 4>> wall(static_cast<size_t>(nbm));
    // Per beam, fixed: the ray's length and the cos and sin of its body-frame angle.
    std::vector<std::array<double, 3>> ray(static_cast<size_t>(nbm));
    for (int64_t bi = 0; bi < nbm; ++bi) {
        int64_t k = P.beams[bi];
        ray[bi][0] = std::sqrt(sq(P.g_body[2 * k] - P.s_body[2 * k]) + sq(P.g_body[2 * k + 1] - P.s_body[2 * k + 1]));
        ray[bi][1] = std::cos(P.angles[k]);
        ray[bi][2] = std::sin(P.angles[k]);
    }
    std::vector<Run> bl, cv;  // blocked runs of one sub-piece; of its first blocker at mid-piece
    RootScratch scr;
    double px[4], py[4];
    const double end_ulps = TOL.end_ulps;
    for (int64_t p = 0; p < P.m; ++p) {
        const double* geo = P.geo + 6 * p;
        // Sub-pieces no longer than max_span (arcs): short pieces sweep thin
        // regions, so few edges are near them and most root searches end at
        // once.  The same expression gives a sub-piece's end and its
        // successor's start, so they touch exactly.
        double span = P.hi[p] - P.lo[p];
        int64_t n_sub = 1;
        if (periodic) {
            double pieces = std::ceil(span / max_span - 1e-12);
            // (A NaN or absurd span is one sub-piece: no float-to-integer overflow.)
            n_sub = pieces > 1.0 && pieces < 1e15 ? static_cast<int64_t>(pieces) : 1;
        }
        double step = span / static_cast<double>(n_sub);
        out.n_sub += n_sub;
        for (int64_t sub = 0; sub < n_sub; ++sub) {
            double plo = P.lo[p] + static_cast<double>(sub) * step;
            double phi_ = sub == n_sub - 1 ? P.hi[p] : P.lo[p] + static_cast<double>(sub + 1) * step;
            double mid = 0.5 * (plo + phi_);
            double cm = 0.0, sm = 0.0, ch = 0.0, sh = 0.0, heading;
            if (periodic) {
                cm = std::cos(mid);
                sm = std::sin(mid);
                ch = std::cos(0.5 * (phi_ - plo));
                sh = std::sin(0.5 * (phi_ - plo));
                heading = mid;
            } else {
                heading = geo[4];
            }
            bool alive = true;
            dyn.clear();
            // Phase A, per beam: the edges blocking the ray at mid-piece lie along
            // that ray, so a look-up of the cells along it finds them all.
            for (int64_t bi = 0; bi < nbm; ++bi) {
                int64_t k = P.beams[bi];
                Form& O = fO[bi];
                Form& H = fH[bi];
                beam_forms(periodic, geo, P.s_body[2 * k], P.s_body[2 * k + 1], P.g_body[2 * k], P.g_body[2 * k + 1], O, H);
                scale[bi] = form_scale(periodic, O, H);
                double t = heading + P.angles[k];
                double ex = std::cos(t), ey = std::sin(t);
                double nx_ = -ey, ny_ = ex;
                PieceBox& q = boxes[bi];
                auto [a0, a1] = dot_extent(periodic, O, ex, ey, plo, phi_, cm, sm, ch, sh);
                auto [b0, b1] = dot_extent(periodic, H, ex, ey, plo, phi_, cm, sm, ch, sh);
                q.U0 = std::min(a0, b0) - margin;
                q.U1 = std::max(a1, b1) + margin;
                std::tie(a0, a1) = dot_extent(periodic, O, nx_, ny_, plo, phi_, cm, sm, ch, sh);
                std::tie(b0, b1) = dot_extent(periodic, H, nx_, ny_, plo, phi_, cm, sm, ch, sh);
                q.V0 = std::min(a0, b0) - margin;
                q.V1 = std::max(a1, b1) + margin;
                // Axis-aligned boxes of the origin and hit paths.
                std::tie(q.ox0, q.ox1) = dot_extent(periodic, O, 1.0, 0.0, plo, phi_, cm, sm, ch, sh);
                std::tie(q.oy0, q.oy1) = dot_extent(periodic, O, 0.0, 1.0, plo, phi_, cm, sm, ch, sh);
                std::tie(q.hx0, q.hx1) = dot_extent(periodic, H, 1.0, 0.0, plo, phi_, cm, sm, ch, sh);
                std::tie(q.hy0, q.hy1) = dot_extent(periodic, H, 0.0, 1.0, plo, phi_, cm, sm, ch, sh);
                q.ex = ex;
                q.ey = ey;
                wall[bi][3] = -1.0;
                int64_t own = P.hit_edges[p * P.K + k];
                if (own >= 0) {
                    double wnx = E.n.x(own), wny = E.n.y(own);
                    double inc;
                    if (periodic) {
                        // n . e(theta), e the beam's direction at heading theta.
                        double ca = ray[bi][1], sa_ = ray[bi][2];
                        double a_ = wnx * ca + wny * sa_, b_ = wny * ca - wnx * sa_;
                        inc = sin_range(a_ * cm + b_ * sm, b_ * cm - a_ * sm, ch, sh).second;
                    } else {
                        inc = wnx * ex + wny * ey;
                    }
                    wall[bi][0] = wnx;
                    wall[bi][1] = wny;
                    wall[bi][2] = E.c[own];
                    double length = ray[bi][0];
                    // The origin's height above the line must dwarf what segment_blocks
                    // calls "on a wall" (ray_param of the length or end_ulps ulps of the
                    // coordinates); then the ray's point at parameter 1 - RAY_PARAM is at
                    // least this high.
                    double big = std::max({std::fabs(q.ox0), std::fabs(q.ox1), std::fabs(q.oy0), std::fabs(q.oy1), std::fabs(q.hx0),
                                           std::fabs(q.hx1), std::fabs(q.hy0), std::fabs(q.hy1), scale[bi]});
                    if (-inc * length >= 4.0 * (ray_param * length + end_ulps * big)) wall[bi][3] = -inc * ray_param * length;
                }
                auto [omx, omy] = form_at(periodic, O, mid, cm, sm);
                auto [hmx, hmy] = form_at(periodic, H, mid, cm, sm);
                ++stamp;
                int64_t first_cover =
                    scan_mid_ray(omx, omy, hmx, hmy, 2.0 * margin, g, seen.data(), stamp, E.a, E.b, q, margin, ray_param, collinear, scale[bi]);
                if (first_cover == -2) {  // blocked at mid-piece by an edge that cannot change status: dead
                    alive = false;
                    break;
                }
                if (first_cover >= 0) {
                    // Does the one blocker at mid-piece block the whole piece?
                    Edge e = E.at(first_cover);
                    ++out.n_event;
                    if (periodic && phi_ - plo > min_piece && arc_events_free(O, H, plo, phi_, cm, sm, e, min_piece, rounding)) {
                        alive = false;  // no event: blocked throughout, as at mid-piece
                        break;
                    }
                    cv.clear();
                    blocked_runs(periodic, O, H, scale[bi], plo, phi_, cm, sm, e, scr, cv);
                    double sp = phi_ - plo;
                    for (const Run& r : cv) {
                        if (r.lo <= plo + TOL.cover * sp && r.hi >= phi_ - TOL.cover * sp) alive = false;
                    }
                    if (!alive) break;
                }
            }
            if (!alive) continue;
            // Phase B, per beam: every status-changing edge meeting the oriented box.
            for (int64_t bi = 0; bi < nbm; ++bi) {
                const PieceBox& q = boxes[bi];
                double ex = q.ex, ey = q.ey, nx_ = -ey, ny_ = ex;
                double U0 = q.U0, U1 = q.U1, V0 = q.V0, V1 = q.V1;
                // The box (grown once more, for the grid look-up only), corners in order.
                double pad = margin;
                px[0] = (U0 - pad) * ex + (V0 - pad) * nx_;
                py[0] = (U0 - pad) * ey + (V0 - pad) * ny_;
                px[1] = (U1 + pad) * ex + (V0 - pad) * nx_;
                py[1] = (U1 + pad) * ey + (V0 - pad) * ny_;
                px[2] = (U1 + pad) * ex + (V1 + pad) * nx_;
                py[2] = (U1 + pad) * ey + (V1 + pad) * ny_;
                px[3] = (U0 - pad) * ex + (V1 + pad) * nx_;
                py[3] = (U0 - pad) * ey + (V1 + pad) * ny_;
                ++stamp;
                int64_t nc = query_polygon(px, py, g, seen.data(), stamp, cand.data());
                for (int64_t ci = 0; ci < nc; ++ci) {
                    int64_t e = cand[ci];
                    double Ax = E.a.x(e), Ay = E.a.y(e), Bx = E.b.x(e), By = E.b.y(e);
                    if (behind_hit_line(wall[bi][0], wall[bi][1], wall[bi][2], wall[bi][3], Ax, Ay, Bx, By, rounding)) continue;
                    int state = classify(Ax, Ay, Bx, By, q, margin);
                    if (state == 0) continue;
                    ++out.n_cand;
                    if (state == 2) dyn.emplace_back(bi, e);
                }
            }
            // Exact blocked intervals of every status-changing edge.
            bl.clear();
            for (auto [bi, ei] : dyn) {
                const Form& O = fO[bi];
                const Form& H = fH[bi];
                Edge e = E.at(ei);
                ++out.n_event;
                if (periodic && phi_ - plo > min_piece && arc_events_free(O, H, plo, phi_, cm, sm, e, min_piece, rounding)) {
                    // No event: the status at mid-piece holds throughout.
                    auto [ox, oy] = form_at(periodic, O, mid, cm, sm);
                    auto [hx, hy] = form_at(periodic, H, mid, cm, sm);
                    if (segment_blocks(ox, oy, hx, hy, e.ax, e.ay, e.bx, e.by, ray_param, collinear, scale[bi])) bl.push_back({plo, phi_});
                    continue;
                }
                blocked_runs(periodic, O, H, scale[bi], plo, phi_, cm, sm, e, scr, bl);
            }
            // The piece minus the union of the blocked intervals.
            size_t w = 0;
            for (const Run& r : bl) {
                double l = std::max(r.lo, plo), h = std::min(r.hi, phi_);
                if (h > l) bl[w++] = {l, h};
            }
            bl.resize(w);
            const int64_t n_bl = static_cast<int64_t>(w);
            sort_runs(bl.data(), n_bl);
            double cur = plo;
            int64_t s = 0;
            while (true) {
                double end = s < n_bl ? bl[s].lo : phi_;
                if (end - cur > min_piece) {
                    if (!out.row.empty() && out.row.back() == p && cur - out.hi.back() <= 10 * min_piece) {
                        // Touches the part kept before it (the previous sub-piece's end): one interval.
                        out.hi.back() = std::max(out.hi.back(), end);
                    } else {
                        out.row.push_back(p);
                        out.lo.push_back(cur);
                        out.hi.push_back(end);
                    }
                }
                if (s >= n_bl) break;
                // One union run: intervals whose lo does not exceed the running max of hi.
                double run_hi = bl[s].hi;
                ++s;
                while (s < n_bl && !(bl[s].lo > run_hi)) {
                    run_hi = std::max(run_hi, bl[s].hi);
                    ++s;
                }
                cur = std::max(run_hi, end);
            }
        }
    }
}

// ----------------------------------------------------------------------
// row-wise entry points (tests)

// segment_blocks row by row over (n, 2) arrays.
static void segments_block_rows(Points o, Points h, Points q1, Points q2, uint8_t* out) {
    for (int64_t r = 0; r < o.n; ++r)
        out[r] = segment_blocks(o.x(r), o.y(r), h.x(r), h.y(r), q1.x(r), q1.y(r), q2.x(r), q2.y(r), TOL.ray_param, TOL.collinear);
}

// blocked_runs for rows (piece r, edge r): pieces geo/lo/hi and edges ea/eb/en/ec one per row, beam k
// with body-frame origin (sx, sy) and hit point (gx, gy).
static void blocked_runs_rows(bool periodic, const double* geo, const double* lo, const double* hi, int64_t n, double sx, double sy,
                              double gx, double gy, Points ea, Points eb, Points en, const double* ec, std::vector<int64_t>& row,
                              std::vector<Run>& runs) {
    RootScratch scr;
    Form O, H;
    for (int64_t r = 0; r < n; ++r) {
        beam_forms(periodic, geo + 6 * r, sx, sy, gx, gy, O, H);
        size_t before = runs.size();
        double m = 0.5 * (lo[r] + hi[r]);
        double tcm = periodic ? std::cos(m) : 0.0, tsm = periodic ? std::sin(m) : 0.0;
        Edge e{ea.x(r), ea.y(r), eb.x(r), eb.y(r), en.x(r), en.y(r), ec[r]};
        blocked_runs(periodic, O, H, form_scale(periodic, O, H), lo[r], hi[r], tcm, tsm, e, scr, runs);
        row.insert(row.end(), runs.size() - before, r);
    }
}

static std::pair<std::vector<double>, std::vector<double>> split_runs(const std::vector<Run>& runs) {
    std::vector<double> lo(runs.size()), hi(runs.size());
    for (size_t s = 0; s < runs.size(); ++s) {
        lo[s] = runs[s].lo;
        hi[s] = runs[s].hi;
    }
    return {std::move(lo), std::move(hi)};
}

void bind_blocking(nb::module_& mod) {
    using namespace nb::literals;
    mod.def(
        "trim_blocked",
        [](bool periodic, Mat geo, Vec lo, Vec hi, IMat hit_edges, double max_span, Mat2 s_body, Mat2 g_body, Vec angles, IVec beams, Mat2 ea,
           Mat2 eb, Mat2 en, Vec ec, const EdgeGrid& grid, double margin) {
            int64_t m = len(lo), K = rows(s_body), n_edges = rows(ea);
            require(geo.shape(0) == static_cast<size_t>(m) && geo.shape(1) == 6 && len(hi) == m,
                    "trim_blocked: geo (m, 6), lo and hi (m,)");
            require(hit_edges.shape(0) == static_cast<size_t>(m) && hit_edges.shape(1) == static_cast<size_t>(K),
                    "trim_blocked: hit_edges must be (m, K)");
            require(rows(g_body) == K && len(angles) == K, "trim_blocked: s_body, g_body and angles need one row per beam");
            require(indices_in(beams.data(), len(beams), 0, K), "trim_blocked: beam index out of range");
            require(rows(eb) == n_edges && rows(en) == n_edges && len(ec) == n_edges && grid.n_edges == n_edges,
                    "trim_blocked: ea, eb, en, ec and the grid need one row per edge");
            require(indices_in(hit_edges.data(), m * K, -1, n_edges), "trim_blocked: hit edge out of range");
            require(max_span > 0, "trim_blocked: max_span must be positive");
            Pieces P{periodic, geo.data(),    lo.data(),     hi.data(),     hit_edges.data(), m, K, s_body.data(), g_body.data(),
                     angles.data(), beams.data(), len(beams)};
            EdgeSet E{Points(ea), Points(eb), Points(en), ec.data()};
            Kept out;
            {
                nb::gil_scoped_release unlocked;
                // Kept parts are usually fewer than pieces (room reserved, not touched).
                for (auto* v : {&out.lo, &out.hi}) v->reserve(static_cast<size_t>(2 * m + 64));
                out.row.reserve(static_cast<size_t>(2 * m + 64));
                trim_blocked(P, max_span, E, grid.view(), margin, out);
            }
            return nb::make_tuple(to_numpy(std::move(out.row)), to_numpy(std::move(out.lo)), to_numpy(std::move(out.hi)), out.n_cand,
                                  out.n_event, out.n_sub);
        },
        "periodic"_a, "geo"_a, "lo"_a, "hi"_a, "hit_edges"_a, "max_span"_a, "s_body"_a, "g_body"_a, "angles"_a, "beams"_a, "ea"_a, "eb"_a,
        "en"_a, "ec"_a, "grid"_a, "margin"_a,
        "Step 4: (row, lo, hi) of the kept parts of each piece, and the counts of candidate rows, event rows and sub-pieces.");
    mod.def(
        "segments_block_rows",
        [](Mat2 o, Mat2 h, Mat2 q1, Mat2 q2) {
            int64_t n = rows(o);
            require(rows(h) == n && rows(q1) == n && rows(q2) == n, "segments_block_rows: arrays of equal length");
            std::vector<uint8_t> out(static_cast<size_t>(n));
            {
                nb::gil_scoped_release unlocked;
                segments_block_rows(Points(o), Points(h), Points(q1), Points(q2), out.data());
            }
            return to_numpy_bool(std::move(out));
        },
        "o"_a, "h"_a, "q1"_a, "q2"_a, "Whether each open segment (o, h) meets the closed segment [q1, q2].");
    mod.def(
        "blocked_runs_rows",
        [](bool periodic, Mat geo, Vec lo, Vec hi, double sx, double sy, double gx, double gy, Mat2 ea, Mat2 eb, Mat2 en, Vec ec) {
            int64_t n = len(lo);
            require(geo.shape(0) == static_cast<size_t>(n) && geo.shape(1) == 6 && len(hi) == n && rows(ea) == n && rows(eb) == n &&
                        rows(en) == n && len(ec) == n,
                    "blocked_runs_rows: one piece and one edge per row");
            std::vector<int64_t> row;
            std::vector<Run> runs;
            {
                nb::gil_scoped_release unlocked;
                blocked_runs_rows(periodic, geo.data(), lo.data(), hi.data(), n, sx, sy, gx, gy, Points(ea), Points(eb), Points(en), ec.data(),
                                  row, runs);
            }
            auto [rlo, rhi] = split_runs(runs);
            return nb::make_tuple(to_numpy(std::move(row)), to_numpy(std::move(rlo)), to_numpy(std::move(rhi)));
        },
        "periodic"_a, "geo"_a, "lo"_a, "hi"_a, "sx"_a, "sy"_a, "gx"_a, "gy"_a, "ea"_a, "eb"_a, "en"_a, "ec"_a,
        "Blocked runs (row, lo, hi) of each row's piece by its edge, for beam (s, g).");
}

}  // namespace rangeloc
