// Steps 2 and 3 of the solver (rangeloc.hazmat.curves): the candidate curves
// of every edge pair, trimmed by the six on-edge and facing conditions.
#include "roots.hpp"

namespace rangeloc {

// A trig-free stand-in for atan2(s, c) on the unit circle: 0 at angle 0,
// increasing with the angle, 4 at 2 pi; its derivative is between 1/2 and 1.
inline double pseudo_angle(double c, double s) {
    if (s >= 0.0) {
        if (c >= 0.0) return s / (c + s);
        return 1.0 + (-c) / (s - c);
    }
    if (c < 0.0) return 2.0 + (-s) / (-c - s);
    return 3.0 + c / (c - s);
}

// The angle in [0, 2 pi] of a break point (pseudo-angle p, point (c, s)); 0 and 4 are exact.
inline double break_angle(double p, double c, double s) {
    if (p <= 0.0) return 0.0;
    if (p >= 4.0) return TWO_PI;
    double t = std::atan2(s, c);
    if (t < 0.0) t += TWO_PI;
    return t;
}

// The two points where the line a x + b y + c = 0 meets the unit circle (r2 =
// a^2 + b^2 > 0, c^2 <= r2 up to rounding): f -+ t (-b, a) / r with
// f = -c (a, b) / r^2; going counter-clockwise, the condition a cos + b sin +
// c >= 0 starts to hold at the first point and stops at the second.
inline void line_circle_points(double a, double b, double c, double r2, double (&px)[2], double (&py)[2]) {
    double t = std::sqrt(std::max(1.0 - c * c / r2, 0.0)) / std::sqrt(r2);
    double fx = -c * a / r2, fy = -c * b / r2;
    px[0] = fx + t * b;
    py[0] = fy - t * a;
    px[1] = fx - t * b;
    py[1] = fy + t * a;
}

// Runs of angles where a cos + b sin + c >= 0 for every row (a, b, c) of coef[0 .. n_coef).
//
// Each condition holds on one arc of the unit circle between the two points
// where its line meets the circle (or everywhere, or nowhere, when the line
// misses it or touches it: by the sign of c).  The points come from a square
// root, are ordered by pseudo_angle, and the elementary arcs between
// consecutive ones are in or out by plain comparisons; only the ends of the
// runs become angles (atan2).  Elementary arcs shorter than min_piece carry
// no status, runs not longer than it are dropped.  Runs lie in [0, 2 pi]; one
// that ends at 2 pi is joined to one starting at 0 (hi then exceeds 2 pi).
//
// Returns the number of runs (in r_lo, r_hi: room for n_coef + 1), or -1 if a
// condition holds nowhere.  bp, bc, bs (2 n_coef + 2 break points:
// pseudo-angle, cos, sin) and cps, cpe (n_coef: each condition's arc in
// pseudo-angles, cps < 0 when it holds everywhere) are scratch.
//
// If `close` is given, it is set when two break points fall within 1e-9 of
// each other (pseudo-angle) or a condition that holds nowhere is within `touch` of
// tangency: only then can touch_points find anything.
inline int64_t circle_runs(const double* coef, int64_t n_coef, double min_piece, double* bp, double* bc, double* bs, double* cps,
                           double* cpe, double* r_lo, double* r_hi, bool* close = nullptr, double touch = 0.0) {
    if (close) *close = false;
    int64_t nb = 1;
    bp[0] = 0.0;
    bc[0] = 1.0;
    bs[0] = 0.0;
    for (int64_t q = 0; q < n_coef; ++q) {
        double a = coef[3 * q], b = coef[3 * q + 1], c = coef[3 * q + 2];
        double r2 = a * a + b * b;
        if (!(c * c < r2)) {
            if (!(c >= 0.0) || r2 != r2) {  // (NaN holds nowhere)
                if (close && c * c <= r2 * (1.0 + touch)) *close = true;
                return -1;
            }
            cps[q] = -1.0;
            continue;
        }
        double qx[2], qy[2];
        line_circle_points(a, b, c, r2, qx, qy);
        for (int side = 0; side < 2; ++side) {
            double px = qx[side], py = qy[side];
            double p = pseudo_angle(px, py);
            if (side == 0)
                cps[q] = p;
            else
                cpe[q] = p;
            bp[nb] = p;
            bc[nb] = px;
            bs[nb] = py;
            ++nb;
        }
    }
    bp[nb] = 4.0;
    bc[nb] = 1.0;
    bs[nb] = 0.0;
    ++nb;
    // Insertion sort by pseudo-angle (a dozen entries), carrying the points.
    for (int64_t u = 1; u < nb; ++u) {
        double v = bp[u], vc = bc[u], vs = bs[u];
        int64_t w = u - 1;
        while (w >= 0 && bp[w] > v) {
            bp[w + 1] = bp[w];
            bc[w + 1] = bc[w];
            bs[w + 1] = bs[w];
            --w;
        }
        bp[w + 1] = v;
        bc[w + 1] = vc;
        bs[w + 1] = vs;
    }
    // A pseudo-angle length below min_piece / 2 is an angle length below min_piece.
    double shrt = 0.5 * min_piece;
    int64_t n_run = 0;
    bool in_run = false;
    int64_t lo_k = 0, hi_k = 0;
    for (int64_t u = 0; u < nb - 1; ++u) {
        double l = bp[u], h = bp[u + 1];
        // (Break points this close are where conditions may touch end to end, far beyond
        // the rounding of a root; generically, never.)
        if (close && u > 0 && u + 1 < nb - 1 && h - l <= 1e-9) *close = true;
        if (!(h - l > shrt)) continue;
        double x = 0.5 * (l + h);
        bool keep = true;
        for (int64_t q = 0; q < n_coef; ++q) {
            double ps = cps[q], pe = cpe[q];
            if (ps < 0.0) continue;
            if (!(ps <= pe ? (ps <= x && x <= pe) : (x >= ps || x <= pe))) {
                keep = false;
                break;
            }
        }
        if (keep) {
            if (!in_run) {
                lo_k = u;
                in_run = true;
            }
            hi_k = u + 1;
        } else if (in_run) {
            in_run = false;
            r_lo[n_run] = break_angle(bp[lo_k], bc[lo_k], bs[lo_k]);
            r_hi[n_run] = break_angle(bp[hi_k], bc[hi_k], bs[hi_k]);
            ++n_run;
        }
    }
    if (in_run) {
        r_lo[n_run] = break_angle(bp[lo_k], bc[lo_k], bs[lo_k]);
        r_hi[n_run] = break_angle(bp[hi_k], bc[hi_k], bs[hi_k]);
        ++n_run;
    }
    int64_t w = 0;
    for (int64_t u = 0; u < n_run; ++u) {
        if (r_hi[u] - r_lo[u] > min_piece) {
            r_lo[w] = r_lo[u];
            r_hi[w] = r_hi[u];
            ++w;
        }
    }
    n_run = w;
    double eps = 10 * min_piece;
    if (n_run >= 2 && r_lo[0] <= eps && r_hi[n_run - 1] >= TWO_PI - eps) {
        r_hi[n_run - 1] = TWO_PI + r_hi[0];
        for (int64_t u = 0; u < n_run - 1; ++u) {
            r_lo[u] = r_lo[u + 1];
            r_hi[u] = r_hi[u + 1];
        }
        --n_run;
    }
    return n_run;
}

// Single headings where every condition holds although no run of them does:
// two conditions that hold on arcs touching end to end (a beam aimed exactly
// at a vertex, or running along a wall's line into its end).  The candidates
// are the end points of the arcs of the rows not in `strict`; a candidate is
// kept when every row holds there within `touch` of its scale (|a| + |b| +
// |c|), the rows in `strict` by more than that, and it lies in no run (within
// 10 min_piece).  Such headings are single poses of the locus, left to the
// caller to verify (by ray casting): the slack only admits candidates.
// Returns the number of headings written to pts (room: 2 n_coef), in [0, 2 pi).
inline int64_t touch_points(const double* coef, int64_t n_coef, uint32_t strict, double touch, double min_piece, const double* r_lo,
                            const double* r_hi, int64_t n_run, double* pts) {
    int64_t n_pts = 0;
    double eps = 10 * min_piece;
    for (int64_t q = 0; q < n_coef; ++q) {
        if (strict & (1u << q)) continue;
        double a = coef[3 * q], b = coef[3 * q + 1], c = coef[3 * q + 2];
        double r2 = a * a + b * b;
        if (!(r2 > 0.0) || !(c * c <= r2 * (1.0 + touch))) continue;
        double qx[2], qy[2];
        line_circle_points(a, b, c, r2, qx, qy);
        for (int side = 0; side < 2; ++side) {
            double px = qx[side], py = qy[side];
            double nrm = std::hypot(px, py);
            px /= nrm;
            py /= nrm;
            bool ok = true;
            for (int64_t w = 0; w < n_coef && ok; ++w) {
                double ka = coef[3 * w], kb = coef[3 * w + 1], kc = coef[3 * w + 2];
                double v = ka * px + kb * py + kc, scale = touch * (std::fabs(ka) + std::fabs(kb) + std::fabs(kc));
                ok = (strict & (1u << w)) ? v > scale : v >= -scale;
            }
            if (!ok) continue;
            double th = std::atan2(py, px);
            if (th < 0.0) th += TWO_PI;
            if (th >= TWO_PI) th -= TWO_PI;
            for (int64_t u = 0; u < n_run && ok; ++u) {
                // (A run may end past 2 pi, a heading a hair below 2 pi be the one at 0.)
                for (double turn : {-TWO_PI, 0.0, TWO_PI})
                    if (th + turn >= r_lo[u] - eps && th + turn <= r_hi[u] + eps) ok = false;
            }
            for (int64_t u = 0; u < n_pts && ok; ++u)
                if (std::fabs(pmod(th - pts[u] + PI, TWO_PI) - PI) <= eps) ok = false;
            if (ok) pts[n_pts++] = th;
        }
    }
    return n_pts;
}

// The edges' geometry as stage 1 reads it (rows of the workspace's arrays).
struct Edges {
    Points normals, directions, a, mid;
    const double* offsets;
    const double* lengths;
    const double* dir_err;
};

// Stage-1 output: arcs (row, lo, hi, geo: center, u, v) and segments (row, lo, hi, geo: p0, tau, theta).
struct Curves {
    std::vector<int64_t> a_row;
    std::vector<double> a_lo, a_hi, a_geo;
    std::vector<int64_t> s_row;
    std::vector<double> s_lo, s_hi, s_geo;
};

// Segment pieces of the parallel pair (ei, ej), appended to out.
//
// Hit 2 on the line of edge j, measured with edge i's normal (they agree
// within rounding): n_i . (p + R(theta) g2) = n_i . m_j with p on line i
// shifted by R(theta) g1 -- one degree-1 equation in theta, at most two
// headings.  For each, the slide parameter s (metres along edge i, from next
// to it: a map far from (0, 0) would make s large and its rounding coarse)
// runs where both hits lie within their edges; both rays must face their
// walls.
static void segment_pieces(int64_t r, int64_t ei, int64_t ej, const Edges& E, double g1x, double g1y, double g2x, double g2y, double phi1,
                           double phi2, double tangent, double seg_min, double touch, Curves& out) {
    double n1x = E.normals.x(ei), n1y = E.normals.y(ei), n2x = E.normals.x(ej), n2y = E.normals.y(ej);
    double wx = g2x - g1x, wy = g2y - g1y;
    double mjx = E.mid.x(ej), mjy = E.mid.y(ej);
    // c = n_i . (a_i - m_j), not offsets[i] - n_i . m_j: for identical or collinear walls far
    // from (0, 0) the difference of two large offsets is all rounding, and with hit points
    // close together (small w) that rounding would move the heading by 1e-7 rad and more.
    double c0 = n1x * (E.a.x(ei) - mjx) + n1y * (E.a.y(ei) - mjy);
    auto [x1, x2] = linear_roots(n1x * wx + n1y * wy, -n1x * wy + n1y * wx, c0, tangent);
    if (std::isnan(x1)) return;
    // A tangent root comes back twice: keep one copy.
    double d = pmod(x1 - x2 + PI, TWO_PI) - PI;
    int n_roots = std::fabs(d) < 1e-12 ? 1 : 2;
    double tx = E.directions.x(ei), ty = E.directions.y(ei);
    double ax = E.a.x(ei), ay = E.a.y(ei);
    for (int q = 0; q < n_roots; ++q) {
        double th = q == 0 ? x1 : x2;
        double c = std::cos(th), sn = std::sin(th);
        double r1x = c * g1x - sn * g1y, r1y = sn * g1x + c * g1y;
        double r2x = c * g2x - sn * g2y, r2y = sn * g2x + c * g2y;
        double rho = E.offsets[ei] - (n1x * r1x + n1y * r1y);
        double ta = tx * ax + ty * ay;
        double p0x = rho * n1x + ta * tx, p0y = rho * n1y + ta * ty;
        double q1 = tx * (p0x + r1x - ax) + ty * (p0y + r1y - ay);
        double lo1 = -q1, hi1 = E.lengths[ei] - q1;
        double djx = E.directions.x(ej), djy = E.directions.y(ej);
        double kappa = djx * tx + djy * ty;
        double q2 = djx * (p0x + r2x - E.a.x(ej)) + djy * (p0y + r2y - E.a.y(ej));
        double r_a = (0.0 - q2) / kappa, r_b = (E.lengths[ej] - q2) / kappa;
        double lo = std::max(lo1, std::min(r_a, r_b));
        double hi = std::min(hi1, std::max(r_a, r_b));
        double f1 = n1x * std::cos(th + phi1) + n1y * std::sin(th + phi1);
        double f2 = n2x * std::cos(th + phi2) + n2y * std::sin(th + phi2);
        // (Within rounding: the touching slack plus the walls' direction uncertainty, as
        // for parallel walls.)
        double graze = touch + E.dir_err[ei] + E.dir_err[ej];
        if (std::fabs(f1) <= graze || std::fabs(f2) <= graze) {
            // A beam parallel to its wall within rounding runs along the wall's line, its
            // origin on that line (identical walls and opposite beams, say): ray casting
            // stops it at the wall's nearer end, so no slide of poses holds, only the
            // single poses where that beam's hit is at an end of its edge, for the caller
            // to verify (as touch points are).  The other beam must face its wall.
            bool graze1 = std::fabs(f1) <= graze, graze2 = std::fabs(f2) <= graze;
            if ((!graze1 && !(f1 < 0)) || (!graze2 && !(f2 < 0))) continue;
            double slack = touch * (1.0 + E.lengths[ei] + E.lengths[ej]);
            double rlo = std::min(r_a, r_b), rhi = std::max(r_a, r_b);
            double ends[4];
            int n_ends = 0;
            if (graze1) ends[n_ends++] = lo1, ends[n_ends++] = hi1;
            if (graze2) ends[n_ends++] = rlo, ends[n_ends++] = rhi;
            for (int k = 0; k < n_ends; ++k) {
                double sv = ends[k];
                bool inside = sv >= lo1 - slack && sv <= hi1 + slack && sv >= rlo - slack && sv <= rhi + slack;
                bool repeated = false;
                for (int e = 0; e < k; ++e) repeated |= std::fabs(ends[e] - sv) <= slack;
                if (!inside || repeated) continue;
                out.s_row.push_back(r);
                out.s_lo.push_back(sv);
                out.s_hi.push_back(sv);
                out.s_geo.insert(out.s_geo.end(), {p0x, p0y, tx, ty, pmod(th, TWO_PI)});
            }
            continue;
        }
        bool facing = f1 < 0 && f2 < 0;
        if (facing && !(hi - lo > seg_min) && hi - lo >= -touch * (1.0 + E.lengths[ei] + E.lengths[ej])) {
            // Slide ranges touching end to end (both hits at edge ends): a single pose, for the
            // caller to verify (see touch_points).
            lo = hi = 0.5 * (lo + hi);
        } else if (!(facing && hi - lo > seg_min)) {
            continue;
        }
        out.s_row.push_back(r);
        out.s_lo.push_back(lo);
        out.s_hi.push_back(hi);
        out.s_geo.insert(out.s_geo.end(), {p0x, p0y, tx, ty, pmod(th, TWO_PI)});
    }
}

// The candidate curves of every pair (i[r], j[r]), trimmed by the six on-edge and facing conditions.
//
// Non-parallel pairs: the ellipse, and the runs of headings where the six
// conditions (degree 1 in theta) hold -- hit position along each edge >= 0
// and <= its length, each ray travelling against its edge's free-side
// normal; circle_runs intersects the arcs where they hold (a run ending at
// 2 pi is joined to one starting at 0, hi then exceeds 2 pi).  Parallel pairs
// (the sine of the angle between the walls below TOL.parallel plus both
// edges' direction uncertainty dir_err): segments, see segment_pieces
// (pieces not longer than seg_min metres dropped).
static void stage1(const int64_t* i, const int64_t* j, int64_t n, const Edges& E, double g1x, double g1y, double g2x, double g2y,
                   double phi1, double phi2, double seg_min, double touch, Curves& out) {
    const double min_piece = TOL.min_piece;
    // Room for the most there can be: 7 runs per pair (alternating runs between
    // 14 break points), 2 segments per parallel pair.  Only the pages written
    // are ever touched; growing instead would copy, and fault in fresh pages,
    // at every reallocation (12 % of stage 1 at 10,000 edges).
    const size_t un = static_cast<size_t>(n);
    out.a_row.reserve(7 * un + 16);
    out.a_lo.reserve(7 * un + 16);
    out.a_hi.reserve(7 * un + 16);
    out.a_geo.reserve(6 * (7 * un + 16));
    out.s_row.reserve(2 * un + 2);
    out.s_lo.reserve(2 * un + 2);
    out.s_hi.reserve(2 * un + 2);
    out.s_geo.reserve(5 * (2 * un + 2));
    double coef[18], pts[12];
    double bp[14], bc[14], bs[14], cps[6], cpe[6], r_lo[8], r_hi[8];
    double e1x = std::cos(phi1), e1y = std::sin(phi1);
    double e2x = std::cos(phi2), e2y = std::sin(phi2);
    for (int64_t r = 0; r < n; ++r) {
        int64_t ei = i[r], ej = j[r];
        double n1x = E.normals.x(ei), n1y = E.normals.y(ei), n2x = E.normals.x(ej), n2y = E.normals.y(ej);
        double det = n1x * n2y - n1y * n2x;
        if (std::fabs(det) < TOL.parallel + E.dir_err[ei] + E.dir_err[ej]) {
            // Parallel (or identical) walls: the heading is fixed, the position slides (segments).
            segment_pieces(r, ei, ej, E, g1x, g1y, g2x, g2y, phi1, phi2, TOL.tangent, seg_min, touch, out);
            continue;
        }
        // M^-1 [r1, r2] with M = [n1; n2], as in traits.pair_ellipse.
        // The center relative to vertex a[ei] (so c1 = 0): far from the origin the offsets are
        // large, and nearly parallel walls would multiply their rounding by 1 / det.
        double rx = E.a.x(ei), ry = E.a.y(ei);
        double c1 = 0.0, c2 = n2x * (E.a.x(ej) - rx) + n2y * (E.a.y(ej) - ry);
        double dcx = (n2y * c1 - n1y * c2) / det, dcy = (-n2x * c1 + n1x * c2) / det;
        double cx = rx + dcx, cy = ry + dcy;
        double r1 = -(n1x * g1x + n1y * g1y), r2 = -(n2x * g2x + n2y * g2y);
        double ux = (n2y * r1 - n1y * r2) / det, uy = (-n2x * r1 + n1x * r2) / det;
        r1 = -(n1x * -g1y + n1y * g1x);
        r2 = -(n2x * -g2y + n2y * g2x);
        double vx = (n2y * r1 - n1y * r2) / det, vy = (-n2x * r1 + n1x * r2) / det;
        for (int side = 0; side < 2; ++side) {
            int64_t edge = side == 0 ? ei : ej;
            double gx = side == 0 ? g1x : g2x, gy = side == 0 ? g1y : g2y;
            double ex = side == 0 ? e1x : e2x, ey = side == 0 ? e1y : e2y;
            // Hit point form: center + cos (u + g) + sin (v + perp g).
            double h1x = ux + gx, h1y = uy + gy;
            double h2x = vx - gy, h2y = vy + gx;
            double dx = E.directions.x(edge), dy = E.directions.y(edge);
            double ta = h1x * dx + h1y * dy;
            double tb = h2x * dx + h2y * dy;
            // Along the edge from its first vertex: (c - a_edge) . d, with c - a_edge from
            // small differences (not two dot products of ~1e4 m far from the origin).
            double tc = dx * ((rx - E.a.x(edge)) + dcx) + dy * ((ry - E.a.y(edge)) + dcy);
            double* k = coef + 9 * side;
            k[0] = ta;
            k[1] = tb;
            k[2] = tc;
            k[3] = -ta;
            k[4] = -tb;
            k[5] = -tc + E.lengths[edge];
            double nx_ = E.normals.x(edge), ny_ = E.normals.y(edge);
            k[6] = -(nx_ * ex + ny_ * ey);
            k[7] = -(nx_ * -ey + ny_ * ex);
            k[8] = 0.0;
        }
        bool close = false;
        int64_t nrun = circle_runs(coef, 6, min_piece, bp, bc, bs, cps, cpe, r_lo, r_hi, &close, touch);
        for (int64_t s = 0; s < nrun; ++s) {
            out.a_row.push_back(r);
            out.a_lo.push_back(r_lo[s]);
            out.a_hi.push_back(r_hi[s]);
            out.a_geo.insert(out.a_geo.end(), {cx, cy, ux, uy, vx, vy});
        }
        if (!close) continue;
        // Rows 2 and 5 (facing) strictly: a ray running along its wall reaches it edge-on,
        // and the vertex it stops at belongs to the neighbouring wall, which it faces.
        int64_t npts = touch_points(coef, 6, (1u << 2) | (1u << 5), touch, min_piece, r_lo, r_hi, std::max<int64_t>(nrun, 0), pts);
        for (int64_t s = 0; s < npts; ++s) {
            out.a_row.push_back(r);
            out.a_lo.push_back(pts[s]);
            out.a_hi.push_back(pts[s]);
            out.a_geo.insert(out.a_geo.end(), {cx, cy, ux, uy, vx, vy});
        }
    }
}

void bind_curves(nb::module_& m) {
    using namespace nb::literals;
    m.def("pseudo_angle", &pseudo_angle, "c"_a, "s"_a, "A trig-free, increasing stand-in for atan2(s, c) on the unit circle, in [0, 4].");
    m.def(
        "circle_runs",
        [](Mat coef, double min_piece) {
            int64_t n = static_cast<int64_t>(coef.shape(0));
            require(coef.shape(1) == 3, "circle_runs: coef must be (n, 3)");
            size_t nn = static_cast<size_t>(n);
            std::vector<double> bp(2 * nn + 2), bc(2 * nn + 2), bs(2 * nn + 2), cps(nn + 1), cpe(nn + 1);
            std::vector<double> lo(nn + 1), hi(nn + 1);
            int64_t k = circle_runs(coef.data(), n, min_piece, bp.data(), bc.data(), bs.data(), cps.data(), cpe.data(), lo.data(), hi.data());
            lo.resize(static_cast<size_t>(std::max<int64_t>(k, 0)));
            hi.resize(lo.size());
            return nb::make_tuple(k, to_numpy(std::move(lo)), to_numpy(std::move(hi)));
        },
        "coef"_a, "min_piece"_a, "Runs of angles where every row's a cos + b sin + c >= 0: (count or -1 if one holds nowhere, lo, hi).");
    m.def(
        "stage1",
        [](IVec i, IVec j, Mat2 normals, Vec offsets, Mat2 directions, Mat2 a, Mat2 mid, Vec lengths, Vec dir_err, double g1x, double g1y,
           double g2x, double g2y, double phi1, double phi2, double seg_min, double touch) {
            int64_t m_e = rows(normals);
            require(len(i) == len(j), "stage1: i and j must have the same length");
            require(len(offsets) == m_e && rows(directions) == m_e && rows(a) == m_e && rows(mid) == m_e && len(lengths) == m_e &&
                        len(dir_err) == m_e,
                    "stage1: every edge array must have one row per edge");
            require(indices_in(i.data(), len(i), 0, m_e) && indices_in(j.data(), len(j), 0, m_e), "stage1: edge index out of range");
            Edges E{Points(normals), Points(directions), Points(a), Points(mid), offsets.data(), lengths.data(), dir_err.data()};
            Curves out;
            {
                nb::gil_scoped_release unlocked;
                stage1(i.data(), j.data(), len(i), E, g1x, g1y, g2x, g2y, phi1, phi2, seg_min, touch, out);
            }
            size_t na = out.a_row.size(), ns = out.s_row.size();
            return nb::make_tuple(to_numpy(std::move(out.a_row)), to_numpy(std::move(out.a_lo)), to_numpy(std::move(out.a_hi)),
                                  to_numpy(std::move(out.a_geo), {na, 6}), to_numpy(std::move(out.s_row)), to_numpy(std::move(out.s_lo)),
                                  to_numpy(std::move(out.s_hi)), to_numpy(std::move(out.s_geo), {ns, 5}));
        },
        "i"_a, "j"_a, "normals"_a, "offsets"_a, "directions"_a, "a"_a, "mid"_a, "lengths"_a, "dir_err"_a, "g1x"_a, "g1y"_a, "g2x"_a, "g2y"_a,
        "phi1"_a, "phi2"_a, "seg_min"_a, "touch"_a,
        "Stage 1: (arc row, lo, hi, geo (n, 6)) and (segment row, lo, hi, geo (n, 5)) of the pairs (i, j).");
}

}  // namespace rangeloc
