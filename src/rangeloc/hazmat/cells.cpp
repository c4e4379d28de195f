// Bounded-noise cells: heading slices and convex polygons guaranteed to hold
// every pose whose true readings lie within the bounds (rangeloc.hazmat.cells).
//
// Soundness is the contract: every approximation enlarges.  For a pair of
// walls (i, j) hit by the base beams, the positions at a fixed heading theta
// form a parallelogram P(theta) (the hit conditions are linear in the position
// and in the hit points, which range over convex sets G_k of the body frame);
// over a slice [ta, tb] the sweep of P lies in conv(P(ta) u P(tb)) grown by
// the chord error eps = (tb - ta)^2 / 8 * max |p''|.  Cells are clipped by
// strips that hold every hit within its edge over the slice, and removed only
// where an edge provably blocks the first lo_k metres of a beam for every pose
// of the cell.  Nearly parallel walls use, per beam, the rectangle in its wall's
// frame of the positions whose hit can lie on the wall over the slice (wall_box);
// the further beams of K >= 3 rigs the set of positions from which a beam can
// hit an edge at a distance in [lo_k, hi_k] over the slice (an edge plus an
// annular sector, enclosed by a convex polygon).
#include <cstring>

#include "common.hpp"
#include "convex.hpp"
#include "grid.hpp"

namespace rangeloc {

namespace {

constexpr int MAX_G = 12;
//: Walls whose normals' cross product is below this use the sector cells
//: (the parallelogram's frame 1 / det would be ill-conditioned).
constexpr double DET_MIN = 1e-3;
//: Slices (rad) at which the further beams of K >= 3 rigs branch on the edge they hit.
constexpr double BRANCH_SPAN = 0.05;
//: Widest slice (rad) of nearly parallel walls, whose cells are sectors.
constexpr double SECTOR_SPAN = 0.02;
//: Convex pieces one slice may split into when blocked regions are subtracted.
constexpr size_t MAX_PIECES = 64;
//: Pieces left by blocking go on as one child when their hull is at most this much larger than they are.
constexpr double HULL_SLACK = 1.25;
//: A slice ends a region (and is halved further) when the on-edge strips cut at least this share of its cell.
constexpr double END_CUT = 0.02;

struct BeamSpec {
    Pt s;           // origin, body frame (m)
    double phi;     // nominal direction, body frame (rad)
    double lo, hi;  // true distance bounds (m)
    double ang;     // direction error bound (rad)
    Pt gbar;        // nominal hit point, body frame
    Pt G[MAX_G];    // convex polygon holding every possible body-frame hit point
    int nG;
    double gmax;    // max |g| over G
    double grad;    // max |g - gbar| over G
    double s_norm, s_angle;  // |s| and its direction (the offset path's radius and phase)
};

struct Params {
    double kappa;      // chord error target, relative to the cell's transverse width
    double max_span;   // longest slice (rad)
    double min_span;   // shortest slice (rad)
    int block_depth;   // extra halvings of slices that an edge blocks in part
    double margin;     // rounding margin (m)
    int64_t budget;    // most slices examined, per call
};

struct Walls {
    Points a, b, n, t;
    const double* len;
};

// Convex pieces of non-free space: piece q has vertices xy[start[q] .. start[q + 1]) (CCW);
// edge_piece[e]: the piece that has wall e as one of its edges (-1: none known).
struct Obstacles {
    int64_t n = 0;
    const int64_t* start = nullptr;
    const double* xy = nullptr;
    const int64_t* edge_piece = nullptr;
};

// Coefficients (cos, sin) of m . R(theta) g.
inline Pt form(Pt m, Pt g) { return {m.x * g.x + m.y * g.y, m.y * g.x - m.x * g.y}; }

inline std::pair<double, double> form_range_ends(Pt m, const BeamSpec& B, Pt ua, Pt ub);

// Range of m . R(theta) g over theta in [ta, tb] and g in the polygon G (vertices);
// ua, ub: the unit vectors at ta and tb.
inline std::pair<double, double> form_range(Pt m, const BeamSpec& B, double ta, double tb, Pt ua, Pt ub) {
    double lo = INF, hi = -INF;
    if (!(tb - ta < PI)) {
        for (int q = 0; q < B.nG; ++q) {
            Pt f = form(m, B.G[q]);
            auto [l, h] = trig_range(f.x, f.y, ta, tb);
            lo = std::min(lo, l);
            hi = std::max(hi, h);
        }
        return {lo, hi};
    }
    return form_range_ends(m, B, ua, ub);
}

// The same for a slice shorter than a half turn, given the unit vectors of its ends:
// the form (A, B) . u(theta) is largest (|(A, B)|) inside it where (A, B) points
// between u(ta) and u(tb), smallest where -(A, B) does; else at an end.
inline std::pair<double, double> form_range_ends(Pt m, const BeamSpec& B, Pt ua, Pt ub) {
    double lo = INF, hi = -INF;
    for (int q = 0; q < B.nG; ++q) {
        Pt f = form(m, B.G[q]);
        double va = dot(f, ua), vb = dot(f, ub);
        double l = std::min(va, vb), h = std::max(va, vb);
        double ca = crs(ua, f), cb = crs(f, ub);
        if (ca >= 0 && cb >= 0) h = norm(f);
        if (ca <= 0 && cb <= 0) l = -norm(f);
        lo = std::min(lo, l);
        hi = std::max(hi, h);
    }
    return {lo, hi};
}

// Range of m . R(theta) g over g in G at one heading.
inline std::pair<double, double> form_range_at(Pt m, const BeamSpec& B, double c, double s) {
    double lo = INF, hi = -INF;
    for (int q = 0; q < B.nG; ++q) {
        Pt f = form(m, B.G[q]);
        double v = f.x * c + f.y * s;
        lo = std::min(lo, v);
        hi = std::max(hi, v);
    }
    return {lo, hi};
}

// ----------------------------------------------------------------------
// runs of headings: where a cos + b sin + c >= 0 for every condition
struct Runs {
    int n = 0;
    double lo[16], hi[16];
};

// Intersect the runs with the arc where a cos t + b sin t + c >= 0 (grown by `grow` rad).
void intersect_arc(Runs& R, double a, double b, double c, double grow) {
    double r = std::sqrt(a * a + b * b);
    if (!(c == c) || !(r == r)) {  // NaN: the condition tells nothing (keep, sound)
        return;
    }
    if (c >= r) return;  // holds everywhere
    if (c < -r) {
        R.n = 0;
        return;
    }
    double psi = std::atan2(b, a);
    double d = std::acos(std::min(1.0, std::max(-1.0, -c / r))) + grow;
    if (d >= PI) return;
    double s = pmod(psi - d, TWO_PI), len = 2 * d;
    Runs out;
    for (int k = 0; k < R.n; ++k) {
        for (int w = -1; w <= 1; ++w) {
            double l = std::max(R.lo[k], s + w * TWO_PI), h = std::min(R.hi[k], s + len + w * TWO_PI);
            if (h > l && out.n < 16) {
                out.lo[out.n] = l;
                out.hi[out.n] = h;
                ++out.n;
            }
        }
    }
    R = out;
}

// ----------------------------------------------------------------------
// the kernel
struct Cell {
    double ta, tb;
    Poly poly;
    int64_t edges[MAX_NOISE_BEAMS];
    int depth;
    // Per beam, the edges that may block some of the parent's poses (offset and
    // count in the pool of CellMaker::blockers; offset -1: not known yet, look
    // them up in the grid).  A child's poses are among its parent's, so no other
    // edge can block them.
    int64_t blk_off[MAX_NOISE_BEAMS];
    int64_t blk_len[MAX_NOISE_BEAMS];
};

class CellMaker {
  public:
    CellMaker(const Walls& W, const GridView& grid, const Obstacles& obs, const GridView& pgrid, const BeamSpec* beams, int K, int k1,
              int k2, const Params& P)
        : obs(obs), pgrid(pgrid), pseen(static_cast<size_t>(obs.n), -1), W(W), grid(grid), beams(beams), K(K), k1(k1), k2(k2), P(P),
          seen(static_cast<size_t>(W.a.n), -1) {
        for (int k = 0; k < MAX_NOISE_BEAMS; ++k) kill_order[k] = k;
        // Each piece's bounding box (world frame), for box tests before its vertices are copied.
        pbox.resize(4 * static_cast<size_t>(obs.n));
        for (int64_t q = 0; q < obs.n; ++q) {
            double x0 = INF, x1 = -INF, y0 = INF, y1 = -INF;
            for (int64_t v = obs.start[q]; v < obs.start[q + 1]; ++v) {
                x0 = std::min(x0, obs.xy[2 * v]);
                x1 = std::max(x1, obs.xy[2 * v]);
                y0 = std::min(y0, obs.xy[2 * v + 1]);
                y1 = std::max(y1, obs.xy[2 * v + 1]);
            }
            pbox[4 * q] = x0;
            pbox[4 * q + 1] = x1;
            pbox[4 * q + 2] = y0;
            pbox[4 * q + 3] = y1;
        }
    }

    // Output
    std::vector<int64_t> o_row, o_edges, o_start;
    std::vector<double> o_lo, o_hi, o_xy;
    int64_t n_slices = 0, n_killed = 0, n_empty = 0, n_emitted = 0;
    bool coarse = false;

    // The cells of one pair, appended to the output in increasing order of
    // their slices' start (stable: a slice's pieces keep their order).
    void pair(int64_t row, int64_t ei, int64_t ej);

  private:
    const Walls& W;
    const GridView& grid;
    const BeamSpec* beams;
    int K, k1, k2;
    Params P;
    std::vector<int64_t> seen;
    int64_t stamp = 0;
    std::vector<int64_t> cand;

    // the pair in its local frame
    Pt ref;
    int64_t ei, ej;
    bool sector_mode;
    Pt w1, w2, pc;
    double S;

    // Unit vectors of the last few headings asked for: a slice's ends recur in its
    // sweep, strips and blocking tests (each sincos costs more than the look-up).
    mutable double uc_t[8] = {NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN};
    mutable Pt uc_u[8];
    mutable int uc_next = 0;
    Pt U(double t) const {
        for (int k = 0; k < 8; ++k)
            if (uc_t[k] == t) return uc_u[k];
        Pt u = unit_at(t);
        uc_t[uc_next] = t;
        uc_u[uc_next] = u;
        uc_next = (uc_next + 1) & 7;
        return u;
    }

    Pt A(int64_t e) const { return Pt{W.a.x(e), W.a.y(e)} - ref; }
    Pt Bv(int64_t e) const { return Pt{W.b.x(e), W.b.y(e)} - ref; }
    Pt N(int64_t e) const { return {W.n.x(e), W.n.y(e)}; }
    Pt T(int64_t e) const { return {W.t.x(e), W.t.y(e)}; }

    Poly base_cell(double ta, double tb, double* dt_target) const;
    Poly sector_cell(const BeamSpec& B, int64_t e, double ta, double tb) const;
    Poly wall_box(const BeamSpec& B, int64_t e, double ta, double tb) const;
    Poly wall_clip(const Poly& C, const BeamSpec& B, int64_t e, double ta, double tb) const;
    Poly strip_clip(const Poly& C, const BeamSpec& B, int64_t e, double ta, double tb) const;
    double strip_sweep(const Poly& C, const BeamSpec& B, int64_t e, double ta, double tb) const;
    Poly origin_region(const Poly& C, const BeamSpec& B, double ta, double tb) const;
    int block_test(const Poly& C, const BeamSpec& B, int64_t own, double ta, double tb, const int64_t* known, int64_t n_known,
                   std::vector<int64_t>& ids, std::vector<Poly>& partial);
    Poly blocked_region(const Poly& Q, const BeamSpec& B, double ta, double tb, Pt ua, Pt ub, const Poly& H) const;
    std::vector<int64_t> near_;  // block_test's pieces whose blocked regions are built
    bool subtract_blocked(const Cell& c, const std::vector<Poly>* partial, std::vector<Cell>& pieces);
    // The convex pieces of non-free space, and a grid over their bounding boxes.
    Obstacles obs;
    GridView pgrid;
    std::vector<int64_t> pseen;
    SumAxes swept_axes;  // block_test's swept region C + H + sector, by its separating axes
    std::vector<double> pbox;  // per piece: x0, x1, y0, y1 (world frame)
    int64_t pstamp = 0;
    Poly piece_poly(int64_t id) const {
        Poly Q;
        for (int64_t v = obs.start[id]; v < obs.start[id + 1]; ++v) Q.push(Pt{obs.xy[2 * v], obs.xy[2 * v + 1]} - ref);
        return Q;
    }
    void emit_fine(int64_t row, const Cell& part, const std::vector<Cell>& pieces, double dt_target, int min_sub);
    std::vector<int64_t> blockers;  // pool of the cells' blocker lists (one pair at a time)
    void hit_candidates(const Poly& C, const BeamSpec& B, double ta, double tb, std::vector<int64_t>& out);
    void emit(int64_t row, const Cell& c);
    void pair_cells(int64_t row, int64_t ei, int64_t ej);
    void sort_from(size_t first);
    std::vector<size_t> order_;
    std::vector<int64_t> tmp_edges_;
    std::vector<double> tmp_lo_, tmp_hi_, tmp_xy_;
    // Scratch lists, kept from pair to pair and slice to slice (cells are large: no
    // allocation and copy per slice).
    std::vector<Cell> stack, pieces, parts, next_parts, next_pieces;
    std::vector<int64_t> cand_hits, hits, near;
    std::vector<Poly> partial[MAX_NOISE_BEAMS];
    int64_t kills[MAX_NOISE_BEAMS] = {};  // cells each beam's blocking test has killed
    int kill_order[MAX_NOISE_BEAMS];      // beams by decreasing kills
    std::vector<int64_t> pids[MAX_NOISE_BEAMS];
};

// A convex polygon holding {R(theta) s : theta in [ta, tb]}, s = B.s (the origin's offset path).
inline Poly offset_arc(const BeamSpec& B, double ta, double tb) {
    Poly out;
    double r = B.s_norm;
    if (r == 0) {
        out.push({0, 0});
        return out;
    }
    double a0 = B.s_angle;
    Pt pts[64];
    int m = 0;
    int pieces = std::max(1, static_cast<int>(std::ceil((tb - ta) / 0.5)));
    double w = (tb - ta) / pieces;
    for (int q = 0; q < pieces; ++q) m += arc_hull_points(r, a0 + ta + q * w, a0 + ta + (q + 1) * w, pts + m);
    return hull(pts, m);
}

// A convex polygon holding {t u(psi) : t in [lo, hi], psi in [pa, pb]}; ua, ub: u(pa), u(pb).
inline Poly sector_hull(double lo, double hi, double pa, double pb, Pt ua, Pt ub) {
    Pt pts[96];
    int m = 0;
    double width = pb - pa;
    auto inner = [&] {  // the inner arc's hull: its chord, or the apex
        if (lo == 0) {
            pts[m++] = Pt{0, 0};
        } else {
            pts[m++] = lo * ua;
            pts[m++] = lo * ub;
        }
    };
    if (width > 0 && width <= 0.3) {
        // (One piece, the common case: the arc's ends and its tangents' meeting point
        // hi / cos(w / 2) u(mid) = 2 hi (ua + ub) / |ua + ub|^2, from the end vectors
        // without a cos or sin.)
        Pt sum = ua + ub;
        pts[m++] = hi * ua;
        pts[m++] = hi * ub;
        pts[m++] = (2.0 * hi / dot(sum, sum)) * sum;
        inner();
        return hull(pts, m);
    }
    if (width >= PI - 1e-9) {
        // (More than a half turn: the square around the disk.)
        Poly sq;
        sq.push({-hi, -hi});
        sq.push({hi, -hi});
        sq.push({hi, hi});
        sq.push({-hi, hi});
        return sq;
    }
    int pieces = std::max(1, static_cast<int>(std::ceil(width / 0.3)));
    double w = width / pieces;
    for (int q = 0; q < pieces; ++q) m += arc_hull_points(hi, pa + q * w, pa + (q + 1) * w, pts + m);
    inner();
    return hull(pts, m);
}

inline Poly hull_of(const std::vector<Cell>& pieces) {
    Pt pts[2 * POLY_CAP + 2];
    int m = 0;
    Poly all;
    for (const Cell& c : pieces)
        for (int i = 0; i < c.poly.n; ++i) {
            if (m == 2 * POLY_CAP + 2) {
                // (Too many vertices: the hulls so far and the rest, merged as we go.)
                Poly h = hull(pts, m);
                m = 0;
                for (int t = 0; t < h.n; ++t) pts[m++] = h.v[t];
            }
            pts[m++] = c.poly.v[i];
        }
    return hull(pts, m);
}

inline Poly segment_poly(Pt a, Pt b) {
    Poly s;
    s.push(a);
    s.push(b);
    return s;
}

inline Poly negate(const Poly& P) {
    Poly out = P;
    for (int i = 0; i < out.n; ++i) out.v[i] = -1.0 * out.v[i];
    return out;
}

// Minkowski sum that accepts segments and points (hull of pairwise sums for tiny inputs).
inline Poly msum(const Poly& A, const Poly& B) {
    if (A.n >= 3 && B.n >= 3) return minkowski(A, B);
    if (A.n == 2 && B.n >= 3 && B.n + 2 <= POLY_CAP) {
        // (A segment [a0, a1] plus a polygon: the polygon moved to a0 and swept along
        // a1 - a0, in one pass without sorting -- the sector cells' common case.)
        Poly moved = B;
        for (int i = 0; i < moved.n; ++i) moved.v[i] = B.v[i] + A.v[0];
        Poly out = sweep(moved, A.v[1] - A.v[0]);
        out.overflow = out.overflow || A.overflow || B.overflow;
        return out;
    }
    Pt pts[2 * POLY_CAP + 2];
    int m = 0;
    bool over = false;
    for (int i = 0; i < A.n; ++i)
        for (int j = 0; j < B.n; ++j) {
            if (m < 2 * POLY_CAP + 2) pts[m++] = A.v[i] + B.v[j];
            else over = true;
        }
    Poly h = hull(pts, m);
    h.overflow = h.overflow || over;
    return h;
}

// The unit vector (c, s) at the middle of the slice [ta, tb]: the bisector of its
// end vectors (no cos or sin) when the slice is shorter than a half turn.
inline void mid_unit(double ta, double tb, Pt ua, Pt ub, double& c, double& s) {
    Pt m = ua + ub;
    double l = norm(m);
    if (tb - ta < 0.5 * PI && l > 0) {
        c = m.x / l;
        s = m.y / l;
    } else {
        c = std::cos(0.5 * (ta + tb));
        s = std::sin(0.5 * (ta + tb));
    }
}

// dt_target (null: not wanted): the widest slice whose chord error stays within kappa.
Poly CellMaker::base_cell(double ta, double tb, double* dt_target) const {
    const BeamSpec& B1 = beams[k1];
    const BeamSpec& B2 = beams[k2];
    if (sector_mode) {
        Poly cell = wall_clip(wall_box(B1, ei, ta, tb), B2, ej, ta, tb);
        if (!dt_target) return cell;
        // The cell's heights over the wall grow by about hi * dt across a slice: keep
        // that within kappa of the band (hi - lo) of either beam.
        double rel = std::min((B1.hi - B1.lo) / B1.hi, (B2.hi - B2.lo) / B2.hi);
        double& target = *dt_target;
        target = 2.0 * P.kappa * rel;
        // Sharper where the beams meet their walls steeply: each beam's band across its
        // wall (width w_k at mid-slice) moves by its rate r_k (and hi dt^2 / 2 more) across
        // the slice; keep the sum within 2 kappa of the narrower band.
        double c, s;
        mid_unit(ta, tb, U(ta), U(tb), c, s);
        double w = INF, r = 0, gm = 0;
        for (int side = 0; side < 2; ++side) {
            const BeamSpec& B = side == 0 ? B1 : B2;
            Pt n = N(side == 0 ? ei : ej);
            double lo = INF, hi = -INF, rate = 0;
            for (int q = 0; q < B.nG; ++q) {
                Pt f = form(n, B.G[q]);
                double v = f.x * c + f.y * s;
                lo = std::min(lo, v);
                hi = std::max(hi, v);
                rate = std::max(rate, std::fabs(f.y * c - f.x * s));
            }
            w = std::min(w, hi - lo);
            r += rate;
            gm += B.gmax;
        }
        double sharp = std::min(r > 0 ? 2.0 * P.kappa * w / r : INF, std::sqrt(4.0 * P.kappa * w / std::max(gm, 1e-300)));
        target = std::max(target, sharp);
        return cell;
    }
    Pt n1 = N(ei), n2 = N(ej);
    Pt pts[8];
    int m = 0;
    Pt ends[2] = {U(ta), U(tb)};
    for (Pt u : ends) {
        auto [s1lo, s1hi] = form_range_at(n1, B1, u.x, u.y);
        auto [s2lo, s2hi] = form_range_at(n2, B2, u.x, u.y);
        for (double s1 : {s1lo, s1hi})
            for (double s2 : {s2lo, s2hi}) pts[m++] = pc - s1 * w1 - s2 * w2;
    }
    Poly hullp = hull(pts, m);
    double dt = tb - ta;
    // The curvature bound over this slice: p'' = -(w1 f1 + w2 f2) with f_k = n_k . R(theta) g_k
    // (sinusoids in theta), so |p''| <= |w1| max |f1| + |w2| max |f2| over the slice and G --
    // at most the global S (|f_k| <= |g_k|), and much less where a beam meets its wall obliquely.
    double Sk = S;
    if (dt < PI) {
        auto [f1lo, f1hi] = form_range_ends(n1, B1, ends[0], ends[1]);
        auto [f2lo, f2hi] = form_range_ends(n2, B2, ends[0], ends[1]);
        Sk = std::min(S, norm(w1) * std::max(-f1lo, f1hi) + norm(w2) * std::max(-f2lo, f2hi));
    }
    double eps = dt * dt / 8.0 * Sk + P.margin;
    // (Near-repeated vertices dropped first: each edge then has a direction; what that
    // takes off, at most SHORT_EDGE of the extent, is grown back.)
    Poly clean = without_short_edges(hullp);
    Poly cell = clean.n >= 3 ? grown(clean, eps + SHORT_EDGE * extent(hullp)) : minkowski(msum(hullp, octagon(P.margin)), octagon(eps));
    if (!dt_target) return cell;
    // Transverse width at mid-slice, for the chord-error target.
    double c, s;
    mid_unit(ta, tb, ends[0], ends[1], c, s);
    Pt f1 = form(n1, B1.gbar), f2 = form(n2, B2.gbar);
    double d1 = -f1.x * s + f1.y * c, d2 = -f2.x * s + f2.y * c;
    Pt tan = -d1 * w1 - d2 * w2;
    auto [s1lo, s1hi] = form_range_at(n1, B1, c, s);
    auto [s2lo, s2hi] = form_range_at(n2, B2, c, s);
    double tl = norm(tan);
    double width;
    Pt e1 = (s1hi - s1lo) * w1, e2 = (s2hi - s2lo) * w2;
    if (tl > 1e-12 * (S + 1)) {
        Pt perp{-tan.y / tl, tan.x / tl};
        width = std::fabs(dot(perp, e1)) + std::fabs(dot(perp, e2));
    } else {
        width = std::min(norm(e1), norm(e2));
    }
    *dt_target = std::sqrt(8.0 * P.kappa * std::max(width, P.margin) / std::max(Sk, 1e-300));
    return cell;
}

// Positions from which beam B can hit edge e at a distance in [lo, hi], heading in [ta, tb].
Poly CellMaker::sector_cell(const BeamSpec& B, int64_t e, double ta, double tb) const {
    double pa = ta + B.phi - B.ang, pb = tb + B.phi + B.ang;
    Poly sect = sector_hull(B.lo, B.hi, pa, pb, U(pa), U(pb));
    Poly q = msum(segment_poly(A(e), Bv(e)), negate(sect));
    if (B.s.x != 0 || B.s.y != 0) q = msum(q, negate(offset_arc(B, ta, tb)));
    return q;
}

// The positions from which beam B's hit can lie on edge e for a heading in
// [ta, tb], enclosed in the edge's frame: the hit p + R(theta) g (g in G) on the
// edge's line puts n . p in n . a - {n . R(theta) g}, within the edge puts t . p in
// [t . a, t . a + len] - {t . R(theta) g}; both ranges are exact over the slice and
// G (form_range), so the rectangle holds every such position.  For nearly parallel
// walls this is the cell (each beam's rectangle, one clipped by the other): it holds
// what the edge minus the beam's sector holds, less the sector hull's slack, and
// costs four ranges and four clips instead of two Minkowski sums and an intersection.
Poly CellMaker::wall_box(const BeamSpec& B, int64_t e, double ta, double tb) const {
    Pt ua = U(ta), ub = U(tb), n = N(e), t = T(e), a = A(e);
    auto [flo, fhi] = form_range(n, B, ta, tb, ua, ub);
    auto [glo, ghi] = form_range(t, B, ta, tb, ua, ub);
    double v0 = dot(n, a) - fhi - P.margin, v1 = dot(n, a) - flo + P.margin;
    double s0 = dot(t, a) - ghi - P.margin, s1 = dot(t, a) + W.len[e] - glo + P.margin;
    Poly out;
    if (!(v0 <= v1) || !(s0 <= s1)) return out;
    Pt c00 = s0 * t + v0 * n, c10 = s1 * t + v0 * n, c11 = s1 * t + v1 * n, c01 = s0 * t + v1 * n;
    if (crs(t, n) > 0) {
        out.push(c00), out.push(c10), out.push(c11), out.push(c01);
    } else {
        out.push(c00), out.push(c01), out.push(c11), out.push(c10);
    }
    return out;
}

// C clipped to wall_box(B, e, ta, tb) (its four half-planes).
Poly CellMaker::wall_clip(const Poly& C, const BeamSpec& B, int64_t e, double ta, double tb) const {
    if (C.n == 0) return C;
    Pt n = N(e);
    auto [flo, fhi] = form_range(n, B, ta, tb, U(ta), U(tb));
    double na = dot(n, A(e));
    Poly out = clip(C, -1.0 * n, -(na - fhi) + P.margin);
    out = clip(out, n, na - flo + P.margin);
    if (out.overflow) return C;
    return strip_clip(out, B, e, ta, tb);
}

// Clip C to the strip that holds beam B's hit within edge e over the slice.
Poly CellMaker::strip_clip(const Poly& C, const BeamSpec& B, int64_t e, double ta, double tb) const {
    Pt t = T(e);
    auto [tlo, thi] = form_range(t, B, ta, tb, U(ta), U(tb));
    double a0 = dot(t, A(e));
    // a0 - thi <= t . p <= a0 + len - tlo
    Poly out = clip(C, -1.0 * t, -(a0 - thi) + P.margin);
    out = clip(out, t, a0 + W.len[e] - tlo + P.margin);
    return out.overflow ? C : out;
}

// How far the ends of strip_clip's strip move over the slice, relative to C's length
// along the edge: the width of t . R(theta) g over the slice and G, less its width over G
// at mid-slice, over C's extent along t.  A region's end cuts its cell by about that
// fraction more than a single heading would: what sub-slices of the end can win back.
double CellMaker::strip_sweep(const Poly& C, const BeamSpec& B, int64_t e, double ta, double tb) const {
    if (C.n == 0) return 0.0;
    Pt t = T(e), ua = U(ta), ub = U(tb);
    auto [tlo, thi] = form_range(t, B, ta, tb, ua, ub);
    double c, s;
    mid_unit(ta, tb, ua, ub, c, s);
    auto [mlo, mhi] = form_range_at(t, B, c, s);
    double lo = INF, hi = -INF;
    for (int i = 0; i < C.n; ++i) {
        double v = dot(t, C.v[i]);
        lo = std::min(lo, v);
        hi = std::max(hi, v);
    }
    double sweep = std::max(0.0, (thi - tlo) - (mhi - mlo));
    return hi > lo ? sweep / (hi - lo) : INF;
}

// The beam origins O = p + R(theta) s of the poses of a cell.
Poly CellMaker::origin_region(const Poly& C, const BeamSpec& B, double ta, double tb) const {
    if (B.s.x == 0 && B.s.y == 0) return C;
    return msum(C, offset_arc(B, ta, tb));
}

// Candidate edges of the grid cells meeting the box [x0, x1] x [y0, y1] (local frame).
static void grid_box(const GridView& g, Pt ref, double x0, double x1, double y0, double y1, std::vector<int64_t>& seen,
                     int64_t stamp, std::vector<int64_t>& out) {
    out.clear();
    int64_t ix0 = g.col(x0 + ref.x), ix1 = g.col(x1 + ref.x);
    int64_t iy0 = g.row(y0 + ref.y), iy1 = g.row(y1 + ref.y);
    for (int64_t iy = iy0; iy <= iy1; ++iy)
        for (int64_t ix = ix0; ix <= ix1; ++ix) {
            int64_t c = iy * g.nx + ix;
            for (int64_t s = g.start[c]; s < g.start[c + 1]; ++s) {
                int64_t e = g.items[s];
                if (seen[e] == stamp) continue;
                seen[e] = stamp;
                out.push_back(e);
            }
        }
}

struct Box {
    double x0, x1, y0, y1;
    // Whether the boxes meet, within g.
    bool meets(const Box& o, double g) const { return x0 <= o.x1 + g && o.x0 <= x1 + g && y0 <= o.y1 + g && o.y0 <= y1 + g; }
};

static void bbox(const Poly& C, double& x0, double& x1, double& y0, double& y1) {
    x0 = y0 = INF;
    x1 = y1 = -INF;
    for (int i = 0; i < C.n; ++i) {
        x0 = std::min(x0, C.v[i].x);
        x1 = std::max(x1, C.v[i].x);
        y0 = std::min(y0, C.v[i].y);
        y1 = std::max(y1, C.v[i].y);
    }
}

// Positions p whose beam B meets the convex region Q (non-free space) strictly
// before lo in both end directions of the slice -- and so in every direction
// between (the two meeting points lie in Q, and so does the segment joining
// them, which every ray between crosses within the triangle of p and the
// two points, within distance lo of p) -- eroded by the rounding margin and,
// for an offset origin O = p + R(theta) s, by the hull of the offset's path.
// A ray meeting non-free space before lo reads less than lo, or starts
// outside free space: no such pose explains the readings.
// (ua, ub: the unit vectors of the end directions pa, pb; H: offset_arc(B, ta, tb), the
// same for every piece of one test, computed there once.)
Poly CellMaker::blocked_region(const Poly& Q, const BeamSpec& B, double ta, double tb, Pt ua, Pt ub, const Poly& H) const {
    double pa = ta + B.phi - B.ang, pb = tb + B.phi + B.ang;
    if (!(B.lo > 0) || pb - pa >= PI - 1e-9 || Q.n < 3) return Poly{};
    Poly K = sweeps_meet(Q, -B.lo * ua, -B.lo * ub);
    if (K.n < 3 || K.overflow) return Poly{};
    // (The rounding margin is taken off where the region is used: kill and subtraction
    // tests ask for a clearance of one margin inside it.)
    if (B.s.x != 0 || B.s.y != 0) {
        K = erode(without_short_edges(K), H);
        if (K.n < 3) return Poly{};
    }
    return K.overflow ? Poly{} : without_short_edges(K);
}

static Box box_of(const Poly& C) {
    Box b;
    bbox(C, b.x0, b.x1, b.y0, b.y1);
    return b;
}

// Whether convex polygons meet (separating axes; within the margin).
static bool polys_meet(const Poly& A, const Poly& B, double margin) {
    if (A.n == 0 || B.n == 0) return false;
    for (int pass = 0; pass < 2; ++pass) {
        const Poly& P = pass == 0 ? A : B;
        const Poly& Q = pass == 0 ? B : A;
        for (int i = 0; i < P.n; ++i) {
            Pt p = P.v[i], q = P.v[i + 1 == P.n ? 0 : i + 1];
            Pt en{q.y - p.y, p.x - q.x};  // outward for CCW
            double c = dot(en, p) + margin * norm(en);
            bool separated = true;
            for (int j = 0; j < Q.n && separated; ++j) separated = dot(en, Q.v[j]) > c;
            if (separated) return false;
        }
    }
    return true;
}

// 0: no piece of non-free space can block beam B for any pose of C; 1: some
// may block some poses (their blocked regions go to `partial`, with the piece
// ids to `ids`); 2: one blocks every pose.  The pieces to test come from
// `known` (the parent's) or, with n_known < 0, from the grid around the swept
// region.
//
// `own` is the wall the cell's poses hit with beam B (-1: not fixed); its convex
// piece Q (edge_piece) is not tested.  Leaving out a piece is sound: a test only
// removes poses, and only infeasible ones.  Q in particular can remove little:
// Q lies on the non-free side of the wall's line, which a ray hitting the wall
// from the free side reaches first at the wall, so Q meets the ray before lo only
// where the hit on the wall's line is nearer than lo -- the cell's own slack (its
// chord-error growth past the band of hits in [lo, hi]).  That slack touches
// nearly every cell, and testing Q made nearly every slice "blocked in part" and
// so halved, for little area.
int CellMaker::block_test(const Poly& C, const BeamSpec& B, int64_t own, double ta, double tb, const int64_t* known, int64_t n_known,
                          std::vector<int64_t>& ids, std::vector<Poly>& partial) {
    ids.clear();
    partial.clear();
    if (!(B.lo > 0) || n_known == 0) return 0;
    double pa = ta + B.phi - B.ang, pb = tb + B.phi + B.ang;
    Pt ua = U(pa), ub = U(pb);
    // The rays' region: the origins (C plus the offset's path H) plus the sector of
    // their first lo metres -- C + H + sector.
    bool offset = B.s.x != 0 || B.s.y != 0;
    Poly H = offset ? offset_arc(B, ta, tb) : Poly{};
    Poly sect = sector_hull(0.0, B.lo, pa, pb, ua, ub);
    // (The swept region is never built: its box is the sum of the boxes, and its
    // separating axes, once a piece passes the box test, are the edge normals of C, H and
    // the sector, each at the sum of the supports.)
    bool have_axes = false;
    Box hb{0, 0, 0, 0};
    if (offset) bbox(H, hb.x0, hb.x1, hb.y0, hb.y1);
    Box rb = box_of(sect), cb = box_of(C);
    Box sb{cb.x0 + rb.x0 + hb.x0, cb.x1 + rb.x1 + hb.x1, cb.y0 + rb.y0 + hb.y0, cb.y1 + rb.y1 + hb.y1};
    Pt da = -B.lo * ua, db = -B.lo * ub;
    const int64_t* list = known;
    int64_t n = n_known;
    if (n_known < 0) {
        double g = P.margin;
        ++pstamp;
        grid_box(pgrid, ref, sb.x0 - g, sb.x1 + g, sb.y0 - g, sb.y1 + g, pseen, pstamp, cand);
        list = cand.data();
        n = static_cast<int64_t>(cand.size());
    }
    int state = 0;
    near_.clear();
    // (blocked_region's conditions: some distance to block within, a slice under a half turn.)
    bool can_block = pb - pa < PI - 1e-9;
    int64_t own_piece = own >= 0 && obs.edge_piece ? obs.edge_piece[own] : -1;
    for (int64_t q = 0; q < n; ++q) {
        int64_t id = list[q];
        if (id == own_piece) continue;
        // (Boxes first, before the vertices are copied: most pieces near the swept region miss it.
        // The piece's box is moved to the local frame as its vertices are, one subtraction each.)
        const double* pb = &pbox[4 * id];
        Box qb{pb[0] - ref.x, pb[1] - ref.x, pb[2] - ref.y, pb[3] - ref.y};
        if (!sb.meets(qb, P.margin)) continue;
        if (!have_axes) {
            swept_axes.build({&C, &sect, &H}, P.margin);
            have_axes = true;
        }
        Poly Q = piece_poly(id);
        if (!sum_meets(swept_axes, Q, P.margin)) continue;
        state = 1;
        ids.push_back(id);
        // (The blocked region lies in Q swept by -lo u(pa) and by -lo u(pb), so in the
        // intersection of those sweeps' boxes -- moved by minus the offset's path H for an
        // offset origin (the region is that intersection moved by -h, for every h in H):
        // where that misses the cell's box, so does the region's, and it is not built.)
        Box ka{std::min(qb.x0, qb.x0 + da.x), std::max(qb.x1, qb.x1 + da.x), std::min(qb.y0, qb.y0 + da.y), std::max(qb.y1, qb.y1 + da.y)};
        Box kb2{std::min(qb.x0, qb.x0 + db.x), std::max(qb.x1, qb.x1 + db.x), std::min(qb.y0, qb.y0 + db.y), std::max(qb.y1, qb.y1 + db.y)};
        Box kk{std::max(ka.x0, kb2.x0) - hb.x1, std::min(ka.x1, kb2.x1) - hb.x0, std::max(ka.y0, kb2.y0) - hb.y1, std::min(ka.y1, kb2.y1) - hb.y0};
        if (!kk.meets(cb, P.margin)) continue;
        // (A piece that blocks every pose is looked for first, without building blocked
        // regions: those are built, below, only when none does.  Every origin of the
        // cell's poses lies in C + H, and its rays in every direction between meet Q
        // strictly before lo when the origins of the vertices of C + H reach Q, shrunk by
        // the margin, within lo in both end directions -- blocked_region's argument; the
        // same test as "C inside the region, clear of its boundary by the margin".)
        if (can_block && cb.x0 >= kk.x0 && cb.x1 <= kk.x1 && cb.y0 >= kk.y0 && cb.y1 <= kk.y1 && reaches_all(Q, C, H, B.lo * ua, B.lo * ub, P.margin)) {
            ids.clear();
            partial.clear();
            return 2;
        }
        near_.push_back(id);
    }
    for (int64_t id : near_) {
        Poly Q = piece_poly(id);
        // (Kq holds positions p, as C does.)
        Poly Kq = blocked_region(Q, B, ta, tb, ua, ub, H);
        if (Kq.n < 3) continue;
        Box kb = box_of(Kq);
        // (A region that misses the cell's box removes nothing from it.)
        if (!kb.meets(cb, 0.0)) continue;
        partial.push_back(Kq);
    }
    return state;
}

// The parts of cell c that no surely blocking edge removes, as convex pieces
// (c minus each blocked region, by the half-planes of its edges).
bool CellMaker::subtract_blocked(const Cell& c, const std::vector<Poly>* partial, std::vector<Cell>& pieces) {
    pieces.clear();
    pieces.push_back(c);
    bool removed = false;
    for (int k = 0; k < K; ++k) {
        for (const Poly& Kb : partial[k]) {
            if (Kb.n < 3) continue;
            Box kbox = box_of(Kb);
            std::vector<Cell>& next = next_pieces;
            next.clear();
            bool full = false;
            for (const Cell& piece : pieces) {
                // (Boxes and separating axes first: most pieces miss most blocked regions.)
                if (!box_of(piece.poly).meets(kbox, 0.0) || !polys_meet(piece.poly, Kb, -P.margin)) {
                    next.push_back(piece);
                    continue;
                }
                Poly in = intersect(piece.poly, Kb);
                // (A blocked part of no consequence is not worth splitting a piece for.)
                if (in.n < 3 || area(in) <= 1e-6 * area(piece.poly)) {
                    next.push_back(piece);
                    continue;
                }
                removed = true;
                Poly rem = piece.poly;
                for (int i = 0; i < Kb.n && rem.n; ++i) {
                    Pt p = Kb.v[i], q = Kb.v[i + 1 == Kb.n ? 0 : i + 1];
                    Pt ed = q - p;
                    Pt nrm{ed.y, -ed.x};  // outward for CCW
                    // The half-plane moved inwards by the margin: what is removed is surely blocked.
                    double cc = dot(nrm, p) - P.margin * norm(ed);
                    Poly outside = clip(rem, -1.0 * nrm, -cc);
                    if (outside.n) {
                        Cell part = piece;
                        part.poly = outside;
                        next.push_back(part);
                    }
                    rem = clip(rem, nrm, cc);
                }
                if (rem.overflow) full = true;
            }
            if (full || next.size() > MAX_PIECES) return removed;  // keep what we have: sound
            pieces.swap(next);
        }
    }
    return removed;
}

// Emit a slice's pieces as cells no wider than the chord-error target, and in
// at least min_sub sub-slices (no narrower than min_span): each sub-slice's
// sweep (and on-edge strips, and the further beams' sectors), intersected with
// each piece.  The blocking tests of the slice hold for its sub-slices (their
// poses are among the slice's).
void CellMaker::emit_fine(int64_t row, const Cell& part, const std::vector<Cell>& pieces, double dt_target, int min_sub) {
    double dt = part.tb - part.ta;
    int m = 1;
    if (dt_target > 0 && dt > dt_target * (1 + 1e-9)) m = static_cast<int>(std::ceil(dt / std::max(dt_target, P.min_span)));
    if (min_sub > m) m = std::max(m, std::min(min_sub, static_cast<int>(dt / P.min_span)));
    if (m > 1 && n_emitted + m * static_cast<int64_t>(pieces.size()) > P.budget) {
        m = 1;
        coarse = true;
    }
    m = std::min(m, 256);
    if (m == 1) {
        for (const Cell& piece : pieces) emit(row, piece);
        return;
    }
    double w = dt / m;
    for (int q = 0; q < m; ++q) {
        double ta = part.ta + q * w, tb = q == m - 1 ? part.tb : part.ta + (q + 1) * w;
        Poly sub = base_cell(ta, tb, nullptr);
        if (sub.n && !sector_mode) {
            sub = strip_clip(sub, beams[k1], ei, ta, tb);
            if (sub.n) sub = strip_clip(sub, beams[k2], ej, ta, tb);
        }
        for (int k = 0; k < K && sub.n; ++k) {
            if (k == k1 || k == k2 || part.edges[k] < 0) continue;
            Poly c2 = intersect(sub, sector_cell(beams[k], part.edges[k], ta, tb));
            if (!c2.overflow) sub = c2;
        }
        if (sub.n == 0 || sub.overflow) {
            if (sub.overflow) {
                // (Cannot happen with the capacities used; the pieces themselves stay sound.)
                for (const Cell& piece : pieces) {
                    Cell c = piece;
                    c.ta = ta;
                    c.tb = tb;
                    emit(row, c);
                }
            }
            continue;
        }
        for (const Cell& piece : pieces) {
            Poly c = intersect(sub, piece.poly);
            if (c.overflow) c = piece.poly;
            if (c.n == 0) continue;
            Cell out = piece;
            out.ta = ta;
            out.tb = tb;
            out.poly = c;
            emit(row, out);
        }
    }
}

// Edges that beam B may hit from a pose of C: near the hit region, facing it.
void CellMaker::hit_candidates(const Poly& C, const BeamSpec& B, double ta, double tb, std::vector<int64_t>& out) {
    Poly Om = origin_region(C, B, ta, tb);
    double pa = ta + B.phi - B.ang, pb = tb + B.phi + B.ang;
    Poly reach = msum(Om, sector_hull(B.lo, B.hi, pa, pb, U(pa), U(pb)));
    double x0, x1, y0, y1;
    bbox(reach, x0, x1, y0, y1);
    double g = P.margin;
    ++stamp;
    grid_box(grid, ref, x0 - g, x1 + g, y0 - g, y1 + g, seen, stamp, near);
    out.clear();
    Pt ua = U(pa), ub = U(pb);
    for (int64_t e : near) {
        Pt n = N(e);
        // Reached from the free side for some direction: min over the arc of n . u < 0.
        double nu_min = std::min(dot(n, ua), dot(n, ub));
        double anti = std::atan2(-n.y, -n.x);
        if (pb - pa >= PI || pa + pmod(anti - pa, TWO_PI) <= pb) nu_min = -1.0;
        if (!(nu_min < 1e-12)) continue;
        if (!segment_meets(reach, A(e), Bv(e), g)) continue;
        out.push_back(e);
    }
}

void CellMaker::emit(int64_t row, const Cell& c) {
    // Near-repeated vertices dropped (the polygon shrinks by rounding at most), then grown by the margin.
    Poly clean = without_short_edges(c.poly);
    double grow = P.margin + SHORT_EDGE * extent(c.poly);
    Poly out = clean.n >= 3 ? grown(clean, grow) : minkowski(msum(clean, octagon(grow)), octagon(grow));
    if (out.overflow || out.n < 3) {
        // (Cannot happen with the capacities used; a bounding box stays sound.)
        double x0, x1, y0, y1;
        bbox(c.poly, x0, x1, y0, y1);
        out = Poly{};
        out.push({x0 - P.margin, y0 - P.margin});
        out.push({x1 + P.margin, y0 - P.margin});
        out.push({x1 + P.margin, y1 + P.margin});
        out.push({x0 - P.margin, y1 + P.margin});
    }
    o_row.push_back(row);
    for (int k = 0; k < K; ++k) o_edges.push_back(c.edges[k]);
    o_lo.push_back(c.ta);
    o_hi.push_back(c.tb);
    o_start.push_back(static_cast<int64_t>(o_xy.size() / 2));
    for (int i = 0; i < out.n; ++i) {
        o_xy.push_back(out.v[i].x + ref.x);
        o_xy.push_back(out.v[i].y + ref.y);
    }
    ++n_emitted;
}

void CellMaker::pair(int64_t row, int64_t i, int64_t j) {
    size_t first = o_lo.size();
    pair_cells(row, i, j);
    sort_from(first);
}

// Output cells first.. in increasing order of lo, stably (the depth-first
// refinement emits a pair's slices out of order; sorted here, per pair, the
// caller's grouping into runs of slices needs no sort of its own).
void CellMaker::sort_from(size_t first) {
    size_t n = o_lo.size() - first;
    bool sorted = true;
    for (size_t c = first + 1; c < o_lo.size() && sorted; ++c) sorted = o_lo[c - 1] <= o_lo[c];
    if (n < 2 || sorted) return;
    order_.resize(n);
    for (size_t c = 0; c < n; ++c) order_[c] = first + c;
    std::stable_sort(order_.begin(), order_.end(), [this](size_t a, size_t b) { return o_lo[a] < o_lo[b]; });
    size_t v0 = static_cast<size_t>(o_start[first]);
    auto vend = [&](size_t c) { return c + 1 < o_lo.size() ? static_cast<size_t>(o_start[c + 1]) : o_xy.size() / 2; };
    tmp_lo_.clear();
    tmp_hi_.clear();
    tmp_edges_.clear();
    tmp_xy_.clear();
    for (size_t c : order_) {
        tmp_lo_.push_back(o_lo[c]);
        tmp_hi_.push_back(o_hi[c]);
        for (int k = 0; k < K; ++k) tmp_edges_.push_back(o_edges[c * K + k]);
        tmp_xy_.insert(tmp_xy_.end(), o_xy.begin() + 2 * o_start[c], o_xy.begin() + 2 * vend(c));
    }
    size_t v = v0;
    for (size_t q = 0; q < n; ++q) {
        size_t c = order_[q];
        size_t count = vend(c) - static_cast<size_t>(o_start[c]);
        order_[q] = count;  // (reused: the vertex count of the q-th cell)
    }
    for (size_t q = 0; q < n; ++q) {
        o_lo[first + q] = tmp_lo_[q];
        o_hi[first + q] = tmp_hi_[q];
        for (int k = 0; k < K; ++k) o_edges[(first + q) * K + k] = tmp_edges_[q * K + k];
        o_start[first + q] = static_cast<int64_t>(v);
        v += order_[q];
    }
    std::copy(tmp_xy_.begin(), tmp_xy_.end(), o_xy.begin() + 2 * v0);
}

void CellMaker::pair_cells(int64_t row, int64_t i, int64_t j) {
    ei = i;
    ej = j;
    ref = {W.a.x(ei), W.a.y(ei)};
    const BeamSpec& B1 = beams[k1];
    const BeamSpec& B2 = beams[k2];
    Pt n1 = N(ei), n2 = N(ej);
    double det = crs(n1, n2);
    sector_mode = std::fabs(det) < DET_MIN;
    Runs R;
    R.n = 1;
    R.lo[0] = 0;
    R.hi[0] = TWO_PI;
    double grow = 1e-9;
    // Facing: each base beam travels against its wall's free-side normal (beam 2 within its angle error).
    {
        Pt f = form(n1, unit_at(B1.phi));
        intersect_arc(R, -f.x, -f.y, 2 * std::sin(0.5 * B1.ang), grow);
        f = form(n2, unit_at(B2.phi));
        intersect_arc(R, -f.x, -f.y, 2 * std::sin(0.5 * B2.ang), grow);
    }
    if (R.n == 0) return;
    if (!sector_mode) {
        w1 = (1.0 / det) * Pt{n2.y, -n2.x};
        w2 = (1.0 / det) * Pt{-n1.y, n1.x};
        pc = dot(n2, A(ej)) * w2;
        S = norm(w1) * B1.gmax + norm(w2) * B2.gmax;
        // Each hit within its edge, for some hit points of the bounds: q . H_k - q . a_e
        // (+ length) >= 0 with q = +-t_e, shifted by its largest change over G.
        for (int side = 0; side < 2; ++side) {
            int64_t e = side == 0 ? ei : ej;
            Pt t = T(e);
            for (double sg : {1.0, -1.0}) {
                Pt q = sg * t;
                double qw1 = dot(q, w1), qw2 = dot(q, w2);
                // Trig coefficients of q . p(theta; g) + q . R(theta) g_side, for g = gbar.
                Pt f1 = form(n1, B1.gbar), f2 = form(n2, B2.gbar);
                Pt own = form(q, side == 0 ? B1.gbar : B2.gbar);
                double a = -qw1 * f1.x - qw2 * f2.x + own.x;
                double b = -qw1 * f1.y - qw2 * f2.y + own.y;
                double c = dot(q, pc) - dot(q, A(e)) + (sg < 0 ? W.len[e] : 0.0);
                // Largest change of (a, b) over the hit sets.
                double shift = 0;
                for (int k = 0; k < 2; ++k) {
                    const BeamSpec& Bk = k == 0 ? B1 : B2;
                    Pt nk = k == 0 ? n1 : n2;
                    double qwk = k == 0 ? qw1 : qw2;
                    double best = 0;
                    for (int v = 0; v < Bk.nG; ++v) {
                        Pt dg = Bk.G[v] - Bk.gbar;
                        Pt fk = form(nk, dg);
                        Pt d{-qwk * fk.x, -qwk * fk.y};
                        if (k == side) {
                            Pt o = form(q, dg);
                            d = d + o;
                        }
                        best = std::max(best, norm(d));
                    }
                    shift += best;
                }
                double round = 1e-12 * (std::fabs(a) + std::fabs(b) + std::fabs(c) + 1.0);
                intersect_arc(R, a, b, c + shift + round, grow);
                if (R.n == 0) return;
            }
        }
    } else {
        // Nearly parallel walls: n_i . (H2 - H1) is fixed by the walls' offsets
        // (within |n_i - s n_j| times half of edge j's length), and H2 - H1 = R(theta)(g2 - g1).
        double sgn = dot(n1, n2) >= 0 ? 1.0 : -1.0;
        Pt dn = n1 - sgn * n2;
        Pt mj = 0.5 * (A(ej) + Bv(ej));
        double center = sgn * dot(n2, A(ej)) + dot(dn, mj);
        double half = norm(dn) * 0.5 * W.len[ej] + B1.grad + B2.grad;
        Pt f = form(n1, B2.gbar - B1.gbar);
        double round = 1e-12 * (std::fabs(center) + half + norm(f) + 1.0);
        intersect_arc(R, f.x, f.y, -center + half + round, grow);
        intersect_arc(R, -f.x, -f.y, center + half + round, grow);
        if (R.n == 0) return;
    }
    // A run ending at 2 pi continues the one starting at 0.
    if (R.n >= 2) {
        int z = -1, t = -1;
        for (int r = 0; r < R.n; ++r) {
            if (R.lo[r] <= 0.0) z = r;
            if (R.hi[r] >= TWO_PI) t = r;
        }
        if (z >= 0 && t >= 0 && z != t) {
            R.hi[t] = TWO_PI + R.hi[z];
            R.lo[z] = R.lo[R.n - 1];
            R.hi[z] = R.hi[R.n - 1];
            if (t == R.n - 1) t = z;
            --R.n;
        }
    }
    // Slices: DFS over halvings.
    stack.clear();
    blockers.clear();
    for (int r = 0; r < R.n; ++r) {
        double span = R.hi[r] - R.lo[r];
        // (Sector cells grow with their slice faster than swept parallelograms: narrower slices.)
        double widest = sector_mode ? std::min(P.max_span, SECTOR_SPAN) : P.max_span;
        int pieces = std::max(1, static_cast<int>(std::ceil(span / widest - 1e-12)));
        double w = span / pieces;
        for (int q = 0; q < pieces; ++q) {
            Cell c;
            c.ta = R.lo[r] + q * w;
            c.tb = q == pieces - 1 ? R.hi[r] : R.lo[r] + (q + 1) * w;
            c.poly = Poly{};
            c.depth = 0;
            for (int k = 0; k < K; ++k) {
                c.edges[k] = -1;
                c.blk_off[k] = -1;
                c.blk_len[k] = 0;
            }
            c.edges[k1] = ei;
            c.edges[k2] = ej;
            stack.push_back(c);
        }
    }
    while (!stack.empty()) {
        Cell cur = stack.back();
        stack.pop_back();
        ++n_slices;
        double dt_target;
        Poly cell = base_cell(cur.ta, cur.tb, &dt_target);
        if (cell.n == 0 || cell.overflow) {
            if (cell.overflow) cell = cur.poly;  // keep the parent (sound)
            if (cell.n == 0) {
                ++n_empty;
                continue;
            }
        }
        // A slice where a hit leaves its edge ends a region: it is refined like a partly blocked one.
        bool at_end = false;
        double end_cut = 0, end_sweep = 0;
        if (!sector_mode) {
            double before = area(cell);
            Poly swept = cell;
            cell = strip_clip(cell, B1, ei, cur.ta, cur.tb);
            double mid = area(cell);
            bool cut1 = cell.n == 0 || mid < before * (1 - 1e-9);
            if (cell.n) cell = strip_clip(cell, B2, ej, cur.ta, cur.tb);
            double after = area(cell);
            bool cut2 = cell.n && after < mid * (1 - 1e-9);
            end_cut = cell.n == 0 ? 1.0 : 1.0 - after / std::max(before, 1e-300);
            at_end = end_cut > END_CUT;
            if (at_end) {
                if (cut1) end_sweep = std::max(end_sweep, strip_sweep(swept, B1, ei, cur.ta, cur.tb));
                if (cut2) end_sweep = std::max(end_sweep, strip_sweep(swept, B2, ej, cur.ta, cur.tb));
            }
        }
        // (Nearly parallel walls: each sub-slice's rectangles carry the on-edge limits, and
        // halving them where a region ends added cells, not tightness.)
        // Intersected with the hull of the parent's pieces (what the parent's
        // blocking left): the child's feasible poses are among the parent's.
        if (cell.n && cur.poly.n >= 3) {
            Poly both = intersect(cell, cur.poly);
            if (!both.overflow) cell = both;
        }
        if (cell.n == 0) {
            ++n_empty;
            continue;
        }
        // Further beams: each must hit a known edge (fixed once chosen) or one of the candidates.
        parts.clear();
        Cell base = cur;
        base.poly = cell;
        parts.push_back(base);
        // (Branching on a further beam's edge only once slices are narrow: at coarse
        // slices nearly every nearby edge is a candidate.  Skipping the clip is sound.)
        bool branch = cur.tb - cur.ta <= BRANCH_SPAN * (1 + 1e-9);
        // At coarse slices, a further beam with no candidate edge at all (none within its
        // reach from the cell, facing it) still empties the slice: every feasible pose has
        // that beam hit some edge at a distance in [lo, hi], and its edge is a candidate.
        // (Measured: most slices of K >= 3 queries end so; found here, before their
        // halvings and blocking tests.)
        if (!branch && K > 2) {
            bool none = false;
            for (int k = 0; k < K && !none; ++k) {
                if (k == k1 || k == k2 || cur.edges[k] >= 0) continue;
                hit_candidates(cell, beams[k], cur.ta, cur.tb, cand_hits);
                none = cand_hits.empty();
            }
            if (none) {
                ++n_empty;
                continue;
            }
        }
        for (int k = 0; k < K && !parts.empty() && branch; ++k) {
            if (k == k1 || k == k2) continue;
            std::vector<Cell>& next = next_parts;
            next.clear();
            for (Cell& pc_ : parts) {
                if (pc_.edges[k] >= 0) {
                    Poly c2 = intersect(pc_.poly, sector_cell(beams[k], pc_.edges[k], pc_.ta, pc_.tb));
                    if (c2.overflow) c2 = pc_.poly;
                    if (c2.n) {
                        pc_.poly = c2;
                        next.push_back(pc_);
                    }
                    continue;
                }
                hit_candidates(pc_.poly, beams[k], pc_.ta, pc_.tb, cand_hits);
                hits = cand_hits;
                for (int64_t e : hits) {
                    Poly c2 = intersect(pc_.poly, sector_cell(beams[k], e, pc_.ta, pc_.tb));
                    if (c2.overflow) c2 = pc_.poly;
                    if (c2.n == 0) continue;
                    Cell child = pc_;
                    child.poly = c2;
                    child.edges[k] = e;
                    next.push_back(child);
                }
            }
            parts.swap(next);
        }
        if (parts.empty()) {
            ++n_empty;
            continue;
        }
        for (Cell& part : parts) {
            bool dead = false;
            // (Beams in the order of how often each has killed a cell so far: a slice that one
            // beam kills needs no other beam's test, and the answer does not depend on the order.)
            for (int q = 0; q < K; ++q) {
                int k = kill_order[q];
                const int64_t* known = part.blk_off[k] >= 0 ? blockers.data() + part.blk_off[k] : nullptr;
                int64_t n_known = part.blk_off[k] >= 0 ? part.blk_len[k] : -1;
                if (block_test(part.poly, beams[k], part.edges[k], part.ta, part.tb, known, n_known, pids[k], partial[k]) == 2) {
                    dead = true;
                    ++kills[k];
                    for (int r = q; r > 0 && kills[kill_order[r - 1]] < kills[kill_order[r]]; --r) std::swap(kill_order[r - 1], kill_order[r]);
                    break;
                }
            }
            if (dead) {
                ++n_killed;
                continue;
            }
            // The cell minus what its blockers surely block: convex pieces (none: dead).
            bool active = subtract_blocked(part, partial, pieces);
            if (pieces.empty()) {
                ++n_killed;
                continue;
            }
            double dt = part.tb - part.ta;
            // Halved where an edge blocks in part, block_depth times: the halves get
            // blocking tests of their own.  Where a region ends (a hit leaves its
            // edge), what tightens the cell is the sweep and the on-edge strips of
            // narrower slices, not more blocking tests: such a slice is emitted in
            // sub-slices, each with its own sweep and strips, intersected with what the
            // slice's blocking left -- as many as bring the strips' ends' movement over a
            // sub-slice within kappa of the cell's length (strip_sweep), and at most as
            // many as the halvings would have made (2^(block_depth - depth)).  (Always the
            // most: 1.1 % less area on office-1000 and 10 % more instructions at 10,000 edges.)
            bool refine = active && part.depth < P.block_depth && dt > P.min_span * 2;
            if (K > 2 && dt > BRANCH_SPAN * (1 + 1e-9)) refine = true;
            if (refine && n_slices >= P.budget) {
                refine = false;
                coarse = true;
            }
            if (refine) {
                double tm = 0.5 * (part.ta + part.tb);
                for (int k = 0; k < K; ++k) {
                    part.blk_off[k] = static_cast<int64_t>(blockers.size());
                    part.blk_len[k] = static_cast<int64_t>(pids[k].size());
                    blockers.insert(blockers.end(), pids[k].begin(), pids[k].end());
                }
                // The pieces go on with their halves: the children's feasible poses lie
                // in the pieces, so the children are intersected with them -- with their
                // hull when that adds little (fewer, larger children), else one by one.
                double sum = 0;
                for (const Cell& piece : pieces) sum += area(piece.poly);
                if (pieces.size() > 1) {
                    Poly h = hull_of(pieces);
                    if (!h.overflow && area(h) <= HULL_SLACK * sum) {
                        Cell whole = pieces[0];
                        whole.poly = h;
                        pieces.assign(1, whole);
                    }
                }
                for (const Cell& piece : pieces) {
                    if (piece.poly.n < 3) {
                        // (A sliver of no area: emitted as it is, never halved.)
                        emit(row, piece);
                        continue;
                    }
                    Cell a = piece, b = piece;
                    for (int k = 0; k < K; ++k) {
                        a.blk_off[k] = b.blk_off[k] = part.blk_off[k];
                        a.blk_len[k] = b.blk_len[k] = part.blk_len[k];
                    }
                    a.tb = tm;
                    b.ta = tm;
                    a.depth = b.depth = part.depth + 1;
                    stack.push_back(b);
                    stack.push_back(a);
                }
            } else {
                // (At a region's end: as many sub-slices as bring the strips' sweep within
                // kappa of the cell's length, at most as many as the halvings would have made.)
                int min_sub = 1;
                if (at_end) {
                    int most = 1 << std::max(0, std::min(P.block_depth - part.depth, 8));
                    // (In doubles first: a cell with no length along its edge sweeps without bound.)
                    double want = std::ceil(end_sweep / P.kappa - 1e-9);
                    min_sub = want >= most ? most : std::max(1, static_cast<int>(want));
                }
                emit_fine(row, part, pieces, dt_target, min_sub);
            }
        }
    }
}

}  // namespace

void bind_cells(nb::module_& m) {
    using namespace nb::literals;
    using F2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
    m.def(
        "noise_cells",
        [](IVec pi, IVec pj, Mat2 a, Mat2 b, Mat2 normals, Mat2 directions, Vec lengths, const EdgeGrid& grid, IVec ob_start, Mat2 ob_xy,
           const EdgeGrid& ob_grid, IVec edge_piece, Mat2 s_body, Vec phi, Vec lo, Vec hi, Vec ang, Mat2 gbar, F2 G, IVec nG, int64_t k1, int64_t k2,
           double kappa, double max_span, double min_span, int64_t block_depth, double margin, int64_t budget) {
            int K = static_cast<int>(phi.shape(0));
            if (K > MAX_NOISE_BEAMS) throw nb::value_error("noise_cells: too many beams");
            if (G.shape(0) != static_cast<size_t>(K) || G.shape(1) != 2 * MAX_G) throw nb::value_error("noise_cells: G must be (K, 2 * 12)");
            std::vector<BeamSpec> beams(K);
            for (int k = 0; k < K; ++k) {
                BeamSpec& B = beams[k];
                B.s = {s_body.data()[2 * k], s_body.data()[2 * k + 1]};
                B.s_norm = norm(B.s);
                B.s_angle = std::atan2(B.s.y, B.s.x);
                B.phi = phi.data()[k];
                B.lo = lo.data()[k];
                B.hi = hi.data()[k];
                B.ang = ang.data()[k];
                B.gbar = {gbar.data()[2 * k], gbar.data()[2 * k + 1]};
                B.nG = static_cast<int>(nG.data()[k]);
                if (B.nG < 1 || B.nG > MAX_G) throw nb::value_error("noise_cells: bad hit-set polygon");
                B.gmax = 0;
                B.grad = 0;
                for (int q = 0; q < B.nG; ++q) {
                    B.G[q] = {G.data()[k * 2 * MAX_G + 2 * q], G.data()[k * 2 * MAX_G + 2 * q + 1]};
                    B.gmax = std::max(B.gmax, norm(B.G[q]));
                    B.grad = std::max(B.grad, norm(B.G[q] - B.gbar));
                }
            }
            Walls W{Points(a), Points(b), Points(normals), Points(directions), lengths.data()};
            GridView g = grid.view();
            if (edge_piece.shape(0) != a.shape(0)) throw nb::value_error("noise_cells: edge_piece must have one entry per edge");
            Obstacles obs{static_cast<int64_t>(ob_start.shape(0)) - 1, ob_start.data(), ob_xy.data(), edge_piece.data()};
            for (size_t e = 0; e < edge_piece.shape(0); ++e)
                if (edge_piece.data()[e] < -1 || edge_piece.data()[e] >= obs.n) throw nb::value_error("noise_cells: edge_piece out of range");
            GridView og = ob_grid.view();
            Params P{kappa, max_span, min_span, static_cast<int>(block_depth), margin, budget};
            CellMaker maker(W, g, obs, og, beams.data(), K, static_cast<int>(k1), static_cast<int>(k2), P);
            {
                nb::gil_scoped_release unlocked;
                size_t n = pi.shape(0);
                for (size_t r = 0; r < n; ++r) maker.pair(static_cast<int64_t>(r), pi.data()[r], pj.data()[r]);
            }
            size_t nc = maker.o_lo.size();
            maker.o_start.push_back(static_cast<int64_t>(maker.o_xy.size() / 2));
            size_t nv = maker.o_xy.size() / 2;
            nb::dict out;
            out["row"] = to_numpy(std::move(maker.o_row));
            out["edges"] = to_numpy(std::move(maker.o_edges), {nc, static_cast<size_t>(K)});
            out["lo"] = to_numpy(std::move(maker.o_lo));
            out["hi"] = to_numpy(std::move(maker.o_hi));
            out["start"] = to_numpy(std::move(maker.o_start));
            out["xy"] = to_numpy(std::move(maker.o_xy), {nv, 2});
            out["slices"] = maker.n_slices;
            out["killed"] = maker.n_killed;
            out["empty"] = maker.n_empty;
            out["coarse"] = maker.coarse;
            return out;
        },
        "i"_a, "j"_a, "a"_a, "b"_a, "normals"_a, "directions"_a, "lengths"_a, "grid"_a, "ob_start"_a, "ob_xy"_a, "ob_grid"_a, "edge_piece"_a, "s_body"_a, "phi"_a, "lo"_a, "hi"_a, "ang"_a, "gbar"_a, "G"_a, "nG"_a, "k1"_a, "k2"_a, "kappa"_a, "max_span"_a,
        "min_span"_a, "block_depth"_a, "margin"_a, "budget"_a,
        "Bounded-noise cells of the edge pairs (i, j): see rangeloc.hazmat.cells.");
    // The convex-geometry routines, bound for the kernel tests: polygons in and out as (n, 2) arrays.
    auto poly_of = [](F2 X, const char* what, size_t min_n, size_t max_n) {
        if (X.shape(1) != 2 || X.shape(0) < min_n || X.shape(0) > max_n)
            throw nb::value_error((std::string(what) + " must be (n, 2) with " + std::to_string(min_n) + ".." + std::to_string(max_n) +
                                   " vertices").c_str());
        Poly out;
        for (size_t i = 0; i < X.shape(0); ++i) out.push({X(i, 0), X(i, 1)});
        return out;
    };
    auto xy_of = [](const Poly& P) {
        std::vector<double> xy;
        for (int i = 0; i < P.n; ++i) xy.insert(xy.end(), {P.v[i].x, P.v[i].y});
        return to_numpy(std::move(xy), {static_cast<size_t>(P.n), 2});
    };
    m.def(
        "convex_erode",
        [poly_of, xy_of](F2 K, F2 H) {
            return xy_of(erode(without_short_edges(poly_of(K, "convex_erode: K", 0, POLY_CAP)), poly_of(H, "convex_erode: H", 1, POLY_CAP)));
        },
        "K"_a, "H"_a,
        "The convex polygon K (counter-clockwise) eroded by the convex polygon H: the points x with x + H inside K "
        "(convex.hpp erode, as the blocked regions of offset beams use it); for the kernel tests.");
    m.def(
        "convex_grown",
        [poly_of, xy_of](F2 P, double r) { return xy_of(grown(poly_of(P, "convex_grown: P", 3, POLY_CAP - 3), r)); },
        "P"_a, "r"_a,
        "A convex polygon holding P + disk(r) for the convex polygon P (counter-clockwise, edges with a direction), "
        "within r / cos(pi / 4) of P (convex.hpp grown, as the cells' chord-error growth and output margin use it); "
        "for the kernel tests.");
    m.def(
        "convex_sweeps_meet",
        [poly_of, xy_of](F2 Q, double dax, double day, double dbx, double dby) {
            // (a sweep adds two vertices)
            return xy_of(sweeps_meet(poly_of(Q, "convex_sweeps_meet: Q", 3, POLY_CAP - 2), {dax, day}, {dbx, dby}));
        },
        "Q"_a, "dax"_a, "day"_a, "dbx"_a, "dby"_a,
        "(Q + [0, da]) intersected with (Q + [0, db]) for the convex polygon Q (counter-clockwise) "
        "(convex.hpp sweeps_meet, as the blocked regions use it); for the kernel tests.");
    m.def(
        "convex_sum_meets",
        [poly_of](F2 A, F2 B, F2 C, F2 Q, double margin) {
            Poly a = poly_of(A, "A", 0, POLY_CAP), b = poly_of(B, "B", 0, POLY_CAP), c = poly_of(C, "C", 0, POLY_CAP), q = poly_of(Q, "Q", 0, POLY_CAP);
            SumAxes ax;
            ax.build({&a, &b, &c}, margin);
            return sum_meets(ax, q, margin);
        },
        "A"_a, "B"_a, "C"_a, "Q"_a, "margin"_a,
        "Whether the Minkowski sum A + B + C of convex polygons (counter-clockwise; C may have no vertex) meets the convex "
        "polygon Q within the margin, by separating axes without the sum (convex.hpp sum_meets, as the blocking tests use it); "
        "for the kernel tests.");
    m.def(
        "convex_reaches_all",
        [poly_of](F2 Q, F2 C, F2 H, double rax, double ray, double rbx, double rby, double margin) {
            return reaches_all(poly_of(Q, "Q", 0, POLY_CAP), poly_of(C, "C", 0, POLY_CAP), poly_of(H, "H", 0, POLY_CAP), {rax, ray}, {rbx, rby},
                               margin);
        },
        "Q"_a, "C"_a, "H"_a, "rax"_a, "ray"_a, "rbx"_a, "rby"_a, "margin"_a,
        "Whether every segment [o, o + ra] and [o, o + rb], o a vertex of C + H, meets the convex polygon Q shrunk by "
        "the margin (convex.hpp reaches_all, the whole-cell kill test); for the kernel tests.");
}

}  // namespace rangeloc
