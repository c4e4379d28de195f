// Root isolation (rangeloc.hazmat.roots): degree-1 trigonometric roots in
// closed form, degree-2 ones by a proven isolation on the half-angle quartic.
// Inline: the stage-1 and blocking kernels call these once per row.
#pragma once

#include "common.hpp"

namespace rangeloc {

// Depth limit of the root isolation's interval halving.
constexpr int MAX_DEPTH = 60;
// Roots and candidates returned per degree-2 polynomial, at most (a degree-2
// trigonometric polynomial has at most four roots).
constexpr int64_t QUAD_WIDTH = 4;
// Capacity of the per-row event buffer (degree-2 roots: at most 4 sign
// changes each, plus candidates near tangencies; degree-1: 2 each).
constexpr int64_t EVENT_CAP = 64;
// Width of the root searches' scratch rows: break points / roots, root
// candidates, the halving stack (which never holds more than MAX_DEPTH + 2
// intervals).
constexpr int64_t SCRATCH_WIDTH = std::max<int64_t>(EVENT_CAP + 2, 2 * MAX_DEPTH + 4);
// Longest stretch (radians) that isolate_quadratic maps to one half-angle
// polynomial; longer ranges are cut into equal stretches.
constexpr double QUARTIC_SPAN = 0.5;

// Scratch of the root searches, one per kernel call (thread).
struct RootScratch {
    double out[SCRATCH_WIDTH];   // break points / roots
    double cand[SCRATCH_WIDTH];  // root candidates
    double sa[SCRATCH_WIDTH];    // the halving stack: interval ends and depths
    double sb[SCRATCH_WIDTH];
    int depth[SCRATCH_WIDTH];
};

// Roots of a cos t + b sin t + c = 0 in [0, 2 pi] (NaN where absent).  A ratio
// |c| / hypot(a, b) up to 1 + tangent is a rounding-level tangency: a double root.
inline std::pair<double, double> linear_roots(double a, double b, double c, double tangent) {
    double r = std::sqrt(a * a + b * b);
    if (!(r > 0.0)) return {NaN, NaN};
    double ratio = -c / r;
    if (!(std::fabs(ratio) <= 1.0 + tangent)) return {NaN, NaN};
    double phi = std::atan2(b, a);
    double delta = std::acos(std::min(std::max(ratio, -1.0), 1.0));
    return {pmod(phi + delta, TWO_PI), pmod(phi - delta, TWO_PI)};
}

// Degree-2 polynomial k0 + k1 cos + k2 sin + k3 cos 2t + k4 sin 2t at the angle whose cosine and sine are c and s.
RL_INLINE double quad_at(double k0, double k1, double k2, double k3, double k4, double c, double s) {
    return k0 + k1 * c + k2 * s + k3 * (c * c - s * s) + k4 * (2.0 * s * c);
}

// Its derivative there.
RL_INLINE double quad_slope(double k0, double k1, double k2, double k3, double k4, double c, double s) {
    (void)k0;
    return -k1 * s + k2 * c - 2 * k3 * (2.0 * s * c) + 2 * k4 * (c * c - s * s);
}

// The root of the monotone quartic P in [a, b], P(a) and P(b) of opposite
// signs.  Newton steps, replaced by bisection whenever a step leaves the
// bracket; stops at steps below eps or where |P| is within noise of zero.
inline double quartic_newton(double p0, double p1, double p2, double p3, double p4, double a, double b, double fa, double noise,
                             double eps) {
    double x = 0.5 * (a + b);
    double out = x;
    for (int it = 0; it < 60; ++it) {
        double fx = (((p4 * x + p3) * x + p2) * x + p1) * x + p0;
        if ((fx <= 0) == (fa <= 0)) {  // the root lies right of x
            a = x;
            fa = fx;
        } else {
            b = x;
        }
        double dfx = ((4.0 * p4 * x + 3.0 * p3) * x + 2.0 * p2) * x + p1;
        double nx = x - fx / dfx;
        if (!std::isfinite(nx) || nx < a || nx > b) nx = 0.5 * (a + b);
        bool at_root = std::fabs(fx) <= noise;
        bool done = (std::fabs(nx - x) <= eps) || at_root || (b - a <= eps);
        if (at_root) nx = x;
        x = nx;
        out = nx;
        if (done) break;
    }
    return out;
}

// Whether isolate_quadratic provably finds nothing on [m - h, m + h].  By
// Taylor, |f| >= |f(m)| - |f'(m)| h - L2 h^2 / 2 there (cm, sm: cos and sin
// of m).  Where that stays above what could leave an interval undecided at
// min_piece (L1 min_piece) or put an end point within rounding of a root,
// the halving would find neither roots nor candidates.
RL_INLINE bool quadratic_free(double k0, double k1, double k2, double k3, double k4, double h, double cm, double sm, double min_piece,
                           double rounding) {
    double a1 = std::fabs(k1) + std::fabs(k2);
    double a2 = std::fabs(k3) + std::fabs(k4);
    double noise = 2.0 * rounding * (std::fabs(k0) + a1 + a2);
    double f0 = quad_at(k0, k1, k2, k3, k4, cm, sm);
    double d0 = quad_slope(k0, k1, k2, k3, k4, cm, sm);
    return std::fabs(f0) - std::fabs(d0) * h - 0.5 * (a1 + 4 * a2) * h * h > (a1 + 2 * a2) * min_piece + 4.0 * noise;
}

// Sign-changing roots of f = k0 + k1 cos + k2 sin + k3 cos 2t + k4 sin 2t in [lo, hi].
//
// (cmid, smid): cos and sin of the midpoint 0.5 (lo + hi).  Appends them to
// scr.out from position n (up to cap) and returns the new count.
//
// Trig-free root isolation with proofs instead of samples.  About the
// midpoint m of a stretch of half-width h <= QUARTIC_SPAN / 2, the half-angle
// substitution t = m + 2 atan(u) turns f into P(u) / (1 + u^2)^2 with P a
// quartic, |u| <= tan(h / 2): same roots, same signs, no trigonometric
// function inside the search.  A u-interval [c - r, c + r] is root-free when
// |P(c)| exceeds its exact Taylor bound |P1(c)| r + |P2(c)| r^2 / 2 +
// |P3(c)| r^3 / 6 + |p4| r^4 (Pk: the k-th derivative; plus rounding noise),
// and P is monotone on it when |P1(c)| exceeds the like bound of P1; a
// monotone interval holds one root exactly when P changes sign across it,
// which safeguarded Newton steps then find to rounding accuracy.  Undecided
// intervals are halved.  Roots of even multiplicity (tangencies) change no
// sign; they are returned only when an interval stays undecided down to
// min_piece (in t), as a candidate break point (harmless, see
// rangeloc.tolerance).  A root within rounding of an end point of a monotone
// interval is that end point.  An identically zero (or non-finite)
// polynomial has no sign change and returns nothing.
//
// Every sign-changing root is returned; candidates (which cluster around a
// tangency) fill the remaining places up to QUAD_WIDTH in all, smallest first.
inline int64_t isolate_quadratic(double k0, double k1, double k2, double k3, double k4, double lo, double hi, double cmid, double smid,
                                 double min_piece, double rounding, RootScratch& scr, int64_t n, int64_t cap) {
    const int64_t cand_cap = SCRATCH_WIDTH;
    int64_t n_cand = 0;
    const int64_t n_first = n;
    if (!(std::isfinite(k0) && std::isfinite(k1) && std::isfinite(k2) && std::isfinite(k3) && std::isfinite(k4))) return n;
    if (k0 == 0.0 && k1 == 0.0 && k2 == 0.0 && k3 == 0.0 && k4 == 0.0) return n;
    if (quadratic_free(k0, k1, k2, k3, k4, 0.5 * (hi - lo), cmid, smid, min_piece, rounding)) return n;
    double scale = std::fabs(k0) + std::fabs(k1) + std::fabs(k2) + std::fabs(k3) + std::fabs(k4);
    int64_t n_stretch = std::max<int64_t>(1, static_cast<int64_t>(std::ceil((hi - lo) / QUARTIC_SPAN)));
    double width = (hi - lo) / static_cast<double>(n_stretch);
    for (int64_t q = 0; q < n_stretch; ++q) {
        double a0 = lo + static_cast<double>(q) * width;
        double b0 = q == n_stretch - 1 ? hi : lo + static_cast<double>(q + 1) * width;
        double mc = 0.5 * (a0 + b0);
        double cm, sm;
        if (n_stretch == 1) {
            cm = cmid;
            sm = smid;
        } else {
            cm = std::cos(mc);
            sm = std::sin(mc);
        }
        // f about mc: k1 cos + k2 sin = K1 cos(t - mc) + K2 sin(t - mc), likewise for 2t.
        double c2 = cm * cm - sm * sm, s2 = 2.0 * sm * cm;
        double K1 = k1 * cm + k2 * sm, K2 = k2 * cm - k1 * sm;
        double K3 = k3 * c2 + k4 * s2, K4 = k4 * c2 - k3 * s2;
        // (1 + u^2)^2 f with cos(t - mc) = (1 - u^2) / (1 + u^2), sin(t - mc) = 2u / (1 + u^2).
        double p0 = k0 + K1 + K3;
        double p1 = 2.0 * K2 + 4.0 * K4;
        double p2 = 2.0 * k0 - 6.0 * K3;
        double p3 = 2.0 * K2 - 4.0 * K4;
        double p4 = k0 - K1 + K3;
        double T = std::tan(0.25 * (b0 - a0));
        double w2 = sq(1.0 + T * T);
        // Rounding of f (and of the rotation above) carried through the factor (1 + u^2)^2.
        double noise = 4.0 * rounding * scale * w2;
        double dnoise = 4.0 * rounding *
                        (std::fabs(p1) + 2.0 * std::fabs(p2) * T + 3.0 * std::fabs(p3) * T * T + 4.0 * std::fabs(p4) * T * T * T);
        // Newton's step tolerance in u: t = mc + 2 atan(u) moves at most twice as far.
        double eps = 0.5 * rounding * (1.0 + std::fabs(mc));
        scr.sa[0] = -T;
        scr.sb[0] = T;
        scr.depth[0] = 0;
        int64_t top = 1;
        while (top > 0) {
            --top;
            double a = scr.sa[top], b = scr.sb[top];
            int d = scr.depth[top];
            double m = 0.5 * (a + b);
            if (d >= MAX_DEPTH) {  // depth exhausted: the midpoint is a candidate
                if (n_cand < cand_cap) scr.cand[n_cand++] = mc + 2.0 * std::atan(m);
                continue;
            }
            double h = 0.5 * (b - a);
            double f0 = (((p4 * m + p3) * m + p2) * m + p1) * m + p0;
            double f1 = ((4.0 * p4 * m + 3.0 * p3) * m + 2.0 * p2) * m + p1;
            double f2 = (12.0 * p4 * m + 6.0 * p3) * m + 2.0 * p2;
            double f3 = 24.0 * p4 * m + 6.0 * p3;
            double h2 = h * h;
            if (std::fabs(f0) - noise >
                std::fabs(f1) * h + std::fabs(f2) * h2 * 0.5 + std::fabs(f3) * h2 * h / 6.0 + std::fabs(p4) * h2 * h2)
                continue;
            if (std::fabs(f1) - dnoise > std::fabs(f2) * h + std::fabs(f3) * h2 * 0.5 + 4.0 * std::fabs(p4) * h2 * h) {
                double fa = (((p4 * a + p3) * a + p2) * a + p1) * a + p0;
                double fb = (((p4 * b + p3) * b + p2) * b + p1) * b + p0;
                if (std::fabs(fa) <= noise || std::fabs(fb) <= noise) {
                    // A root within rounding of an end point is that end point: a candidate.
                    if (n_cand < cand_cap) {
                        if (std::fabs(fa) <= noise)
                            scr.cand[n_cand] = a == -T ? a0 : mc + 2.0 * std::atan(a);
                        else
                            scr.cand[n_cand] = b == T ? b0 : mc + 2.0 * std::atan(b);
                        ++n_cand;
                    }
                } else if ((fa < 0) != (fb < 0)) {
                    if (n < cap) {
                        double u = quartic_newton(p0, p1, p2, p3, p4, a, b, fa, noise, eps);
                        scr.out[n++] = std::min(std::max(mc + 2.0 * std::atan(u), a0), b0);
                    }
                }
                continue;
            }
            if (2.0 * h < min_piece) {
                if (n_cand < cand_cap) scr.cand[n_cand++] = mc + 2.0 * std::atan(m);
                continue;
            }
            scr.sa[top] = a;
            scr.sb[top] = m;
            scr.depth[top] = d + 1;
            scr.sa[top + 1] = m;
            scr.sb[top + 1] = b;
            scr.depth[top + 1] = d + 1;
            top += 2;
        }
    }
    if (n_cand) {
        insertion_sort(scr.cand, n_cand);
        for (int64_t s = 0; s < n_cand; ++s) {
            if (n - n_first >= QUAD_WIDTH || n >= cap) break;
            scr.out[n++] = scr.cand[s];
        }
    }
    return n;
}

}  // namespace rangeloc
