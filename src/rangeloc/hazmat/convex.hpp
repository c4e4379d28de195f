// Small convex polygons of fixed capacity: hulls, half-plane clips,
// Minkowski sums, containment and areas.  The bounded-noise cells are built
// from these; no heap allocation per polygon.
//
// Polygons are counter-clockwise, without repeated vertices.  An empty polygon
// has n == 0.  Operations that would exceed the capacity return a polygon
// flagged `overflow`; callers then keep their larger, sound input instead.
#pragma once

#include <cmath>
#include <initializer_list>
#include <cstring>

#include "common.hpp"

namespace rangeloc {

// (Trivial: the scratch arrays of points below are not zero-filled on every call.)
struct Pt {
    double x, y;
};
inline Pt operator+(Pt a, Pt b) { return {a.x + b.x, a.y + b.y}; }
inline Pt operator-(Pt a, Pt b) { return {a.x - b.x, a.y - b.y}; }
inline Pt operator*(double s, Pt a) { return {s * a.x, s * a.y}; }
inline double dot(Pt a, Pt b) { return a.x * b.x + a.y * b.y; }
inline double crs(Pt a, Pt b) { return a.x * b.y - a.y * b.x; }
inline double norm(Pt a) { return std::sqrt(a.x * a.x + a.y * a.y); }
inline Pt unit_at(double t) { return {std::cos(t), std::sin(t)}; }
inline Pt rot(Pt a, double c, double s) { return {c * a.x - s * a.y, s * a.x + c * a.y}; }

constexpr int POLY_CAP = 64;

struct Poly {
    int n = 0;
    bool overflow = false;
    Pt v[POLY_CAP];
    // Only the n vertices in use are copied (polygons are passed by value everywhere).
    Poly() {}
    Poly(const Poly& o) : n(o.n), overflow(o.overflow) { std::memcpy(v, o.v, sizeof(Pt) * static_cast<size_t>(o.n)); }
    Poly& operator=(const Poly& o) {
        n = o.n;
        overflow = o.overflow;
        std::memmove(v, o.v, sizeof(Pt) * static_cast<size_t>(o.n));
        return *this;
    }
    void push(Pt p) {
        if (n < POLY_CAP) v[n++] = p;
        else overflow = true;
    }
    bool empty() const { return n == 0; }
};

// Convex hull (Andrew's monotone chain) of pts[0..m); collinear points dropped.
// A hull of more than POLY_CAP vertices comes back flagged `overflow`.
inline Poly hull(Pt* pts, int m) {
    Poly h;
    if (m <= 0) return h;
    std::sort(pts, pts + m, [](Pt a, Pt b) { return a.x < b.x || (a.x == b.x && a.y < b.y); });
    if (m == 1) {
        h.push(pts[0]);
        return h;
    }
    // Callers pass at most 2 * POLY_CAP + 2 points (a Minkowski sum of two full polygons).
    Pt tmp[4 * POLY_CAP + 8];
    if (m > 2 * POLY_CAP + 2) {
        h.overflow = true;
        return h;
    }
    int k = 0;
    for (int i = 0; i < m; ++i) {
        while (k >= 2 && crs(tmp[k - 1] - tmp[k - 2], pts[i] - tmp[k - 2]) <= 0) --k;
        tmp[k++] = pts[i];
    }
    for (int i = m - 2, t = k + 1; i >= 0; --i) {
        while (k >= t && crs(tmp[k - 1] - tmp[k - 2], pts[i] - tmp[k - 2]) <= 0) --k;
        tmp[k++] = pts[i];
    }
    for (int i = 0; i < k - 1; ++i) h.push(tmp[i]);
    if (k - 1 <= 0) h.push(pts[0]);
    return h;
}

// The part of P where f(x) <= 0, given f at each vertex (f[i] = dot(nrm, v_i) - c).
// (Loops without the modulo of (i + 1) % n: an integer division per vertex was a
// measurable share of the bounded-noise kernel.)
inline Poly clip_values(const Poly& P, Pt nrm, double c, const double* f) {
    Poly out;
    if (P.n == 0) return out;
    if (P.n == 1) {
        if (dot(nrm, P.v[0]) <= c) out.push(P.v[0]);
        return out;
    }
    auto add = [&out](Pt p) {
        // (A crossing that lands on a kept vertex would repeat it.)
        if (out.n && out.v[out.n - 1].x == p.x && out.v[out.n - 1].y == p.y) return;
        out.push(p);
    };
    for (int i = 0; i < P.n; ++i) {
        int jj = i + 1 == P.n ? 0 : i + 1;
        Pt a = P.v[i], b = P.v[jj];
        double fa = f[i], fb = f[jj];
        if (fa <= 0) add(a);
        if ((fa < 0 && fb > 0) || (fa > 0 && fb < 0)) {
            double t = fa / (fa - fb);
            add(a + t * (b - a));
        }
    }
    if (out.n > 1 && out.v[0].x == out.v[out.n - 1].x && out.v[0].y == out.v[out.n - 1].y) --out.n;
    out.overflow = out.overflow || P.overflow;
    return out;
}

// The part of P where dot(nrm, x) <= c.
inline Poly clip(const Poly& P, Pt nrm, double c) {
    double f[POLY_CAP];
    bool all_in = true;
    for (int i = 0; i < P.n; ++i) {
        f[i] = dot(nrm, P.v[i]) - c;
        int h = i == 0 ? P.n - 1 : i - 1;
        all_in = all_in && f[i] <= 0 && (P.v[i].x != P.v[h].x || P.v[i].y != P.v[h].y);
    }
    // (Nothing cut off -- the common case of the on-edge strips: P itself, as the
    // clip returns it, vertex for vertex, when no vertex repeats its predecessor.)
    if (all_in && P.n >= 3) return P;
    return clip_values(P, nrm, c, f);
}

// Size of a polygon: the larger side of its bounding box.
inline double extent(const Poly& P) {
    double x0 = INF, x1 = -INF, y0 = INF, y1 = -INF;
    for (int i = 0; i < P.n; ++i) {
        x0 = std::min(x0, P.v[i].x);
        x1 = std::max(x1, P.v[i].x);
        y0 = std::min(y0, P.v[i].y);
        y1 = std::max(y1, P.v[i].y);
    }
    return P.n ? std::max(x1 - x0, y1 - y0) : 0.0;
}

//: Edges shorter than this, relative to their polygon's extent, have no
//: direction worth the name (near-repeated vertices from rounding).
constexpr double SHORT_EDGE = 1e-10;

// P intersected with the convex polygon Q (both CCW).  Edges of Q too short to
// have a direction are skipped: that can only enlarge the result.
inline Poly intersect(const Poly& P, const Poly& Q) {
    if (Q.n < 3) return Q.n == 0 ? Poly{} : P;  // degenerate Q: no clip (callers pass real polygons)
    Poly out = P;
    double tiny = SHORT_EDGE * extent(Q);
    double f[POLY_CAP];
    for (int i = 0; i < Q.n && out.n > 0; ++i) {
        Pt a = Q.v[i], b = Q.v[i + 1 == Q.n ? 0 : i + 1];
        Pt e = b - a;
        if (norm(e) <= tiny) continue;
        // Inside is to the left of a -> b: cross(e, x - a) >= 0  <=>  dot(nrm, x) <= dot(nrm, a) with nrm = (e.y, -e.x).
        Pt nrm{e.y, -e.x};
        double c = dot(nrm, a);
        // (Most edges of Q cut nothing off: no copy then.  Or everything: nothing left.
        // Each vertex's value is computed once, for the test and the clip.)
        bool all_in = true, all_out = true;
        for (int k = 0; k < out.n; ++k) {
            double fk = dot(nrm, out.v[k]) - c;
            f[k] = fk;
            all_in = all_in && fk <= 0;
            all_out = all_out && fk > 0;
        }
        if (all_in) continue;
        if (all_out) {
            Poly none;
            none.overflow = out.overflow;
            return none;
        }
        out = clip_values(out, nrm, c, f);
    }
    return out;
}

// Q without the vertices that nearly repeat their predecessor: a polygon
// inside Q (a convex polygon's hull of fewer vertices), whose every edge has
// a direction.  For subtracting Q, where shrinking it is the safe side.
inline Poly without_short_edges(const Poly& Q) {
    double tiny = SHORT_EDGE * extent(Q);
    Poly out;
    for (int i = 0; i < Q.n; ++i) {
        if (out.n && norm(Q.v[i] - out.v[out.n - 1]) <= tiny) continue;
        out.push(Q.v[i]);
    }
    while (out.n > 1 && norm(out.v[0] - out.v[out.n - 1]) <= tiny) --out.n;
    return out;
}

// A convex polygon inside P and Q (for regions that must not grow: no edge of Q is skipped).
inline Poly intersect_inside(const Poly& P, const Poly& Q) {
    Poly q = without_short_edges(Q);
    if (q.n < 3) return Poly{};
    return intersect(P, q);
}

// K eroded by H: the points x with x + h in K for every h in H (K CCW, every
// edge with a direction: without_short_edges).  For convex K that is the
// intersection of K's half-planes, each moved inward by H's support in its
// normal: one clip per edge of K, where intersecting the translates K - h,
// one per vertex of H, costs a polygon intersection each.
inline Poly erode(const Poly& K, const Poly& H) {
    if (K.n < 3 || H.n == 0) return Poly{};
    Poly out = K;
    for (int i = 0; i < out.n; ++i) out.v[i] = K.v[i] - H.v[0];  // (contains the result)
    for (int i = 0; i < K.n && out.n >= 3; ++i) {
        Pt a = K.v[i], e = K.v[i + 1 == K.n ? 0 : i + 1] - a;
        Pt nrm{e.y, -e.x};
        double first = dot(nrm, H.v[0]), support = first;
        for (int h = 1; h < H.n; ++h) support = std::max(support, dot(nrm, H.v[h]));
        // (Where the first vertex of H is the support, K - H.v[0] already lies in the
        // half-plane: clipping at its own edge would only cut rounding slivers, whose
        // near-repeated vertices give edges without a direction.)
        if (support <= first) continue;
        out = clip(out, nrm, dot(nrm, a) - support);
    }
    return out.n < 3 ? Poly{} : out;
}

// Minkowski sum of convex polygons (CCW), by merging their edges by angle.
inline Poly minkowski(const Poly& A, const Poly& B) {
    Poly out;
    if (A.n == 0 || B.n == 0) return out;
    auto lowest = [](const Poly& P) {
        int k = 0;
        for (int i = 1; i < P.n; ++i)
            if (P.v[i].y < P.v[k].y || (P.v[i].y == P.v[k].y && P.v[i].x < P.v[k].x)) k = i;
        return k;
    };
    int ia = lowest(A), ib = lowest(B);
    int na = A.n, nb = B.n;
    int i = 0, j = 0;
    Pt pts[2 * POLY_CAP + 2];
    int m = 0;
    // (Indices wrapped by a subtraction, not a modulo: at most one wrap each.)
    auto at = [](int k, int n) { return k >= n ? k - n : k; };
    while (i < na || j < nb) {
        int a0 = at(ia + i, na), b0 = at(ib + j, nb);
        Pt p = A.v[a0] + B.v[b0];
        if (m < 2 * POLY_CAP + 2) pts[m++] = p;
        Pt ea = A.v[at(a0 + 1, na)] - A.v[a0];
        Pt eb = B.v[at(b0 + 1, nb)] - B.v[b0];
        if (i >= na) {
            ++j;
        } else if (j >= nb) {
            ++i;
        } else {
            double c = crs(ea, eb);
            if (c > 0) ++i;
            else if (c < 0) ++j;
            else {
                ++i;
                ++j;
            }
        }
    }
    // Rounding can leave a vertex a hair off convex: one hull pass makes it exact.
    Poly h = hull(pts, m);
    h.overflow = h.overflow || A.overflow || B.overflow;
    return h;
}

// A convex polygon containing P + disk(r) for a convex polygon P (CCW, n >= 3,
// edges with a direction: see without_short_edges), with fewer vertices than
// P + octagon(r).  It is the intersection of half-planes tangent to P + disk(r):
// at each vertex v, the normal cone from the incoming edge's outward normal to
// the outgoing one's is cut into turns of at most pi / 2 (at its bisector where
// it is wider), and consecutive tangent lines {x : d . x = d . v + r} meet at
// v + r (d_a + d_b) / (1 + d_a . d_b), within r / cos(pi / 4) of v.  (Cuts every
// pi / 4, as the octagon's corners, came within r / cos(pi / 8) but tripled the
// vertices of every cell: each later clip, separating-axis test and output row
// paid for them, for an area of r^2 (tan(pi / 4) - pi / 4) per quarter turn.)  Every tangent half-
// plane holds P + disk(r) (v is where d . x is largest over P for d in v's cone),
// and so does their intersection.  Rounding off convex (a negative turn) falls
// back to the Minkowski sum with the circumscribed octagon.
inline Poly grown(const Poly& P, double r);

inline double area(const Poly& P) {
    double s = 0;
    for (int i = 0; i < P.n; ++i) s += crs(P.v[i], P.v[i + 1 == P.n ? 0 : i + 1]);
    return 0.5 * s;
}

// Whether the closed segment [a, b] meets the convex polygon P (separating axes).
inline bool segment_meets(const Poly& P, Pt a, Pt b, double margin) {
    if (P.n == 0) return false;
    // Axis: the segment's normal.
    Pt e = b - a;
    Pt sn{-e.y, e.x};
    double s0 = dot(sn, a);
    double lo = INF, hi = -INF;
    for (int i = 0; i < P.n; ++i) {
        double d = dot(sn, P.v[i]);
        lo = std::min(lo, d);
        hi = std::max(hi, d);
    }
    double slack = margin * norm(sn);
    if (s0 < lo - slack || s0 > hi + slack) return false;
    // Axes: the polygon's edge normals.
    for (int i = 0; i < P.n; ++i) {
        Pt p = P.v[i], q = P.v[i + 1 == P.n ? 0 : i + 1];
        Pt en{q.y - p.y, p.x - q.x};  // outward for CCW
        double c = dot(en, p);
        double sl = margin * norm(en);
        if (dot(en, a) > c + sl && dot(en, b) > c + sl) return false;
    }
    return true;
}

// Q swept along the segment [0, d]: Q + [0, d] for convex Q (CCW), in O(n):
// the chain of Q facing away from d, then the chain facing d moved by d.
inline Poly sweep(const Poly& Q, Pt d) {
    Poly out;
    int n = Q.n;
    if (n < 3 || (d.x == 0 && d.y == 0)) return Q;
    // Edge i (v_i -> v_{i+1}) faces d when its outward normal (e.y, -e.x) has n . d > 0.
    auto nx = [n](int i) { return i + 1 == n ? 0 : i + 1; };
    auto faces = [&](int i) {
        Pt e = Q.v[nx(i)] - Q.v[i];
        return e.y * d.x - e.x * d.y > 0;
    };
    // The vertex where edges stop facing d (first vertex of the back chain) and where they start.
    int start = -1, stop = -1;
    for (int i = 0; i < n; ++i) {
        bool f = faces(i), g = faces(nx(i));
        if (f && !g) stop = nx(i);   // v_{i+1} ends the facing chain
        if (!f && g) start = nx(i);  // v_{i+1} begins it
    }
    if (start < 0 || stop < 0) return Q;  // (degenerate: every edge parallel to d)
    // Back chain from `stop` to `start` unmoved, facing chain from `start` to `stop` moved by d.
    for (int i = stop;; i = nx(i)) {
        out.push(Q.v[i]);
        if (i == start) break;
    }
    for (int i = start;; i = nx(i)) {
        out.push(Q.v[i] + d);
        if (i == stop) break;
    }
    return out;
}

// (Q + [0, da]) intersected with (Q + [0, db]) for convex Q (CCW).  The second
// sweep's half-planes are Q's edges, each at its support c + max(0, n . db), and
// its two sides along db; the first sweep already lies within every edge
// half-plane whose support is no tighter than its own (c + max(0, n . da)), so
// only the others and the sides clip it: a few clips, not a polygon intersection.
// (Edges too short to have a direction clip at most a rounding sliver too much:
// the result can only shrink, as blocked regions may.)
inline Poly sweeps_meet(const Poly& Q, Pt da, Pt db) {
    Poly K = sweep(Q, da);
    if (K.n < 3) return K;
    Pt w{-db.y, db.x};
    double wmax = -INF, wmin = INF;
    for (int i = 0; i < Q.n; ++i) {
        double v = dot(w, Q.v[i]);
        wmax = std::max(wmax, v);
        wmin = std::min(wmin, v);
    }
    K = clip(K, w, wmax);
    K = clip(K, -1.0 * w, -wmin);
    for (int i = 0; i < Q.n && K.n >= 3; ++i) {
        Pt a = Q.v[i], e = Q.v[i + 1 == Q.n ? 0 : i + 1] - a;
        Pt nrm{e.y, -e.x};  // outward for CCW
        double na = dot(nrm, da), nb = dot(nrm, db);
        if (na > 0 && nb < na) K = clip(K, nrm, dot(nrm, a) + std::max(0.0, nb));
    }
    return K;
}

// The separating axes of the Minkowski sum of a few convex polygons (CCW),
// without building it: its edges are edges of the terms, so its outward edge
// normals are theirs, each at the sum's support (the edge's own offset plus the
// other terms' supports), here plus the margin.  (Terms with no vertex are left
// out of the sum: a point at the origin.)
struct SumAxes {
    static constexpr int MAX_TERMS = 3;
    Pt n[MAX_TERMS * POLY_CAP];
    double c[MAX_TERMS * POLY_CAP];
    int count = 0;
    const Poly* terms[MAX_TERMS];
    int n_terms = 0;
    void build(std::initializer_list<const Poly*> parts, double margin) {
        count = 0;
        n_terms = 0;
        for (const Poly* X : parts)
            if (X->n > 0 && n_terms < MAX_TERMS) terms[n_terms++] = X;
        for (int t = 0; t < n_terms; ++t) {
            const Poly& X = *terms[t];
            if (X.n < 2) continue;
            for (int i = 0; i < X.n; ++i) {
                Pt p = X.v[i], q = X.v[i + 1 == X.n ? 0 : i + 1];
                Pt en{q.y - p.y, p.x - q.x};
                if (en.x == 0 && en.y == 0) continue;
                double h = dot(en, p);
                for (int u = 0; u < n_terms; ++u) {
                    if (u == t) continue;
                    double hy = -INF;
                    for (int j = 0; j < terms[u]->n; ++j) hy = std::max(hy, dot(en, terms[u]->v[j]));
                    h += hy;
                }
                n[count] = en;
                c[count] = h + margin * norm(en);
                ++count;
            }
        }
    }
};

// Whether the sum (its axes built with the same margin) meets the convex polygon
// Q within the margin: the separating-axis test of the sum against Q (as the
// cells' polys_meet), on the terms' and Q's edge normals, without the sum.
inline bool sum_meets(const SumAxes& ax, const Poly& Q, double margin) {
    if (ax.n_terms == 0 || Q.n == 0) return false;
    for (int k = 0; k < ax.count; ++k) {
        bool separated = true;
        for (int j = 0; j < Q.n && separated; ++j) separated = dot(ax.n[k], Q.v[j]) > ax.c[k];
        if (separated) return false;
    }
    for (int i = 0; i < Q.n; ++i) {
        Pt p = Q.v[i], q = Q.v[i + 1 == Q.n ? 0 : i + 1];
        Pt en{q.y - p.y, p.x - q.x};
        double low = 0;
        for (int t = 0; t < ax.n_terms; ++t) {
            double l = INF;
            for (int j = 0; j < ax.terms[t]->n; ++j) l = std::min(l, dot(en, ax.terms[t]->v[j]));
            low += l;
        }
        if (low > dot(en, p) + margin * norm(en)) return false;
    }
    return true;
}

// Whether every segment [o, o + ra] and [o, o + rb], o a vertex of C + H (each
// vertex of C moved by each vertex of H; H empty: C's vertices), meets the convex
// polygon Q (CCW) shrunk by the margin -- its half-planes moved inward, every edge
// kept (a near-degenerate one can only shrink what is tested against).
inline bool reaches_all(const Poly& Q, const Poly& C, const Poly& H, Pt ra, Pt rb, double margin) {
    if (Q.n < 3 || C.n == 0) return false;
    Pt qn[POLY_CAP];
    double qc[POLY_CAP], qa[POLY_CAP], qb[POLY_CAP];
    for (int i = 0; i < Q.n; ++i) {
        Pt a = Q.v[i], e = Q.v[i + 1 == Q.n ? 0 : i + 1] - a;
        qn[i] = {e.y, -e.x};
        qc[i] = dot(qn[i], a) - margin * norm(qn[i]);
        // (Each direction's rate along every normal, once for all origins.)
        qa[i] = dot(qn[i], ra);
        qb[i] = dot(qn[i], rb);
    }
    // (Cyrus-Beck: the segment's parameters inside every half-plane.)
    auto reaches = [&](Pt o, const double* rate) {
        double t0 = 0, t1 = 1;
        for (int i = 0; i < Q.n; ++i) {
            double f0 = dot(qn[i], o) - qc[i], fr = rate[i];
            if (fr == 0) {
                if (f0 > 0) return false;
                continue;
            }
            double t = -f0 / fr;
            if (fr > 0) t1 = std::min(t1, t);
            else t0 = std::max(t0, t);
            if (t0 > t1) return false;
        }
        return true;
    };
    int nh = H.n > 0 ? H.n : 1;
    for (int i = 0; i < C.n; ++i)
        for (int h = 0; h < nh; ++h) {
            Pt o = H.n > 0 ? C.v[i] + H.v[h] : C.v[i];
            if (!reaches(o, qa) || !reaches(o, qb)) return false;
        }
    return true;
}

// Regular octagon circumscribing the disk of radius r about the origin.
inline Poly octagon(double r) {
    Poly o;
    double R = r / std::cos(PI / 8);
    for (int k = 0; k < 8; ++k) {
        double t = (k + 0.5) * (PI / 4);
        o.push({R * std::cos(t), R * std::sin(t)});
    }
    return o;
}

inline Poly grown(const Poly& P, double r) {
    int n = P.n;
    if (n < 3 || !(r > 0)) return n < 3 ? Poly{} : P;
    Pt nrm[POLY_CAP];
    for (int i = 0; i < n; ++i) {
        Pt e = P.v[i + 1 == n ? 0 : i + 1] - P.v[i];
        double l = norm(e);
        if (!(l > 0)) return minkowski(P, octagon(r));
        nrm[i] = (1.0 / l) * Pt{e.y, -e.x};  // outward for CCW
    }
    // Every turn in [0, pi) and one full turn in all (the normals pass angle 0 once,
    // counter-clockwise): the cones partition the directions.  Else the octagon sum.
    int passes = 0;
    for (int i = 0; i < n; ++i) {
        Pt a = nrm[i == 0 ? n - 1 : i - 1], b = nrm[i];
        double c = crs(a, b);
        if (c < 0 || (c == 0 && dot(a, b) <= 0)) return minkowski(P, octagon(r));
        if (a.y < 0 && b.y >= 0) ++passes;
    }
    if (passes != 1) return minkowski(P, octagon(r));
    // At most two tangent lines per vertex: each corner lies within r / cos(pi / 4) of v.
    Pt pts[2 * POLY_CAP + 2];
    int m = 0;
    for (int i = 0; i < n; ++i) {
        Pt a = nrm[i == 0 ? n - 1 : i - 1], b = nrm[i];  // incoming, outgoing edge normals at v_i
        double ab = dot(a, b);
        if (m + 2 > 2 * POLY_CAP + 2) return minkowski(P, octagon(r));
        if (ab >= 0) {
            // (A turn of at most pi / 2: one tangent corner.)
            pts[m++] = P.v[i] + (r / (1.0 + ab)) * (a + b);
            continue;
        }
        // A turn in (pi / 2, pi): cut at its bisector d, the sum of a turned a quarter
        // left and b turned a quarter right -- well conditioned where a + b is not (a
        // turn near pi) -- so that each half is under pi / 2.
        Pt d{b.y - a.y, a.x - b.x};
        double l = norm(d);
        if (!(l > 0)) return minkowski(P, octagon(r));
        d = (1.0 / l) * d;
        pts[m++] = P.v[i] + (r / (1.0 + dot(a, d))) * (a + d);
        pts[m++] = P.v[i] + (r / (1.0 + dot(d, b))) * (d + b);
    }
    // (Counter-clockwise by construction; exact repeats dropped.)
    Poly h;
    for (int i = 0; i < m; ++i)
        if (h.n == 0 || pts[i].x != h.v[h.n - 1].x || pts[i].y != h.v[h.n - 1].y) h.push(pts[i]);
    while (h.n > 1 && h.v[0].x == h.v[h.n - 1].x && h.v[0].y == h.v[h.n - 1].y) --h.n;
    h.overflow = h.overflow || P.overflow;
    return h;
}

// A convex polygon containing the arc {radius * u(t): t in [ta, tb]} (tb - ta < pi):
// its ends and the meeting point of the tangents at the ends.
inline int arc_hull_points(double radius, double ta, double tb, Pt* out) {
    double h = 0.5 * (tb - ta);
    out[0] = radius * unit_at(ta);
    out[1] = radius * unit_at(tb);
    if (h <= 0) return 2;
    out[2] = (radius / std::cos(h)) * unit_at(ta + h);
    return 3;
}

// Exact range of A cos t + B sin t over [ta, tb] (any width).
inline std::pair<double, double> trig_range(double A, double B, double ta, double tb) {
    double va = A * std::cos(ta) + B * std::sin(ta);
    double vb = A * std::cos(tb) + B * std::sin(tb);
    double lo = std::min(va, vb), hi = std::max(va, vb);
    double r = std::sqrt(A * A + B * B);
    if (r == 0) return {lo, hi};
    if (tb - ta >= TWO_PI) return {-r, r};
    double tmax = std::atan2(B, A);  // where the form is +r; -r half a turn later
    double x = ta + pmod(tmax - ta, TWO_PI);
    if (x <= tb) hi = r;
    x = ta + pmod(tmax + PI - ta, TWO_PI);
    if (x <= tb) lo = -r;
    return {lo, hi};
}

}  // namespace rangeloc
