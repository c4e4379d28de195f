// One ray's first wall on the edge grid, and whether a point lies in free
// space: the per-ray bodies of the ray-casting kernels (raycast.cpp), shared
// with the witness search of bounded-noise regions (witnesses.cpp).
#pragma once

#include "grid.hpp"

namespace rangeloc {

struct Hit {
    double t;      // distance along the ray (metres), INF if no wall within reach
    int64_t edge;  // the wall hit first, -1 if none
};

// Nearest wall along the ray (ox, oy) + t (dx, dy), |d| = 1, up to reach.  A
// wall is hit at distance t > 0 where the ray's line crosses its segment
// (within ray_param of its length at the ends).  A wall parallel to the ray
// (the sine of their angle below TOL.collinear) is hit only if it lies on the
// ray's line (within TOL.collinear of the lengths involved), at its nearer
// end ahead (at 0 if the origin is on it): the crossing formula would divide
// rounding by rounding there.
// Only the grid cells along the ray to reach (grown by pad) are looked at: a
// wall the ray meets there is listed in the cell of the meeting point.
// seen (one entry per edge) marks the walls already tested for this ray with
// stamp, which must differ from every earlier ray's on the same array.
RL_INLINE Hit first_hit(double ox, double oy, double dx, double dy, double reach, double pad, double ray_param, Points a, Points b,
                        GridView g, int64_t* seen, int64_t stamp) {
    const double lo_u = -ray_param, hi_u = 1 + ray_param, collinear = TOL.collinear;
    double fx = ox + dx * reach, fy = oy + dy * reach;
    double best = INF, best_c = INF;
    int64_t best_e = -1, best_ce = -1;
    int64_t iy1 = g.row(std::max(oy, fy) + pad);
    for (int64_t iy = g.row(std::min(oy, fy) - pad); iy <= iy1; ++iy) {
        auto [ix0, ix1] = g.row_cells(ox, oy, fx, fy, pad, iy);
        for (int64_t ix = ix0; ix <= ix1; ++ix) {
            int64_t c = iy * g.nx + ix;
            for (int64_t s = g.start[c], s_end = g.start[c + 1]; s < s_end; ++s) {
                int64_t e = g.items[s];
                if (seen[e] == stamp) continue;
                seen[e] = stamp;
                double ex = b.x(e) - a.x(e), ey = b.y(e) - a.y(e);
                double den = dx * ey - dy * ex;
                double wx = a.x(e) - ox, wy = a.y(e) - oy;
                double len = std::fabs(ex) + std::fabs(ey);
                if (std::fabs(den) <= collinear * len) {
                    double off = wx * dy - wy * dx;
                    if (!(std::fabs(off) <= collinear * (std::fabs(wx) + std::fabs(wy) + len))) continue;
                    double ta = wx * dx + wy * dy, tb = (b.x(e) - ox) * dx + (b.y(e) - oy) * dy;
                    // Both ends ahead: the nearer; one on each side of the origin: 0; both behind: none.
                    double t = (ta > 0.0) == (tb > 0.0) ? std::min(ta, tb) : 0.0;
                    if (t >= 0.0 && t < best_c) {
                        best_c = t;
                        best_ce = e;
                    }
                    continue;
                }
                double t = (wx * ey - wy * ex) / den;
                double u = (wx * dy - wy * dx) / den;
                // Both quotients, then one combined test (& not &&): no branch on
                // t alone, which would mispredict for half the walls and hold
                // the second division back.
                bool hit = (t > 0) & (u >= lo_u) & (u <= hi_u) & (t < best);
                if (hit) {
                    best = t;
                    best_e = e;
                }
            }
        }
    }
    // A collinear wall's end is also an end of the next wall, which the ray crosses there:
    // that wall is the one reported, unless the collinear one is nearer beyond rounding.
    if (best_c < best - ray_param * best_c) {
        best = best_c;
        best_e = best_ce;
    }
    return {best, best_e};
}

// Whether (px, py) lies in free space: an odd number of walls cross the
// horizontal half-line from it towards the nearer side of the grid (free
// space is the inside of its rings, and the walls are those rings' edges).
// A wall counts when its ends lie on either side of the line, one end
// strictly above (the half-open rule: a vertex on the line is counted once).
// Points on a wall get either answer.  seen and stamp as in first_hit.
RL_INLINE bool in_free_space(double px, double py, Points a, Points b, GridView g, int64_t* seen, int64_t stamp) {
    int64_t iy = g.row(py), ix = g.col(px);
    bool right = 2 * ix >= g.nx;  // the half-line crosses fewer cells
    int64_t c0 = iy * g.nx + (right ? ix : 0), c1 = iy * g.nx + (right ? g.nx - 1 : ix);
    bool inside = false;
    for (int64_t s = g.start[c0], s_end = g.start[c1 + 1]; s < s_end; ++s) {
        int64_t e = g.items[s];
        if (seen[e] == stamp) continue;
        seen[e] = stamp;
        double ay = a.y(e), by = b.y(e);
        if ((ay > py) == (by > py)) continue;
        double x = a.x(e) + (py - ay) * (b.x(e) - a.x(e)) / (by - ay);
        if (right ? x > px : x < px) inside = !inside;
    }
    return inside;
}

}  // namespace rangeloc
