// Step 1 of the solver (rangeloc.hazmat.pairs): the ordered edge pairs whose
// distance range contains D and whose walls can face the two rays.
#include "grid.hpp"

namespace rangeloc {

// Smallest squared distance between segments [a1, b1] and [a2, b2] (0 when they meet).
RL_INLINE double segment_dist2(double a1x, double a1y, double b1x, double b1y, double a2x, double a2y, double b2x, double b2y) {
    double d1 = cross(b2x - a2x, b2y - a2y, a1x - a2x, a1y - a2y);
    double d2 = cross(b2x - a2x, b2y - a2y, b1x - a2x, b1y - a2y);
    double d3 = cross(b1x - a1x, b1y - a1y, a2x - a1x, a2y - a1y);
    double d4 = cross(b1x - a1x, b1y - a1y, b2x - a1x, b2y - a1y);
    if (d1 * d2 <= 0 && d3 * d4 <= 0 && !(d1 == 0 && d2 == 0)) return 0.0;
    return std::min({point_segment_dist2(a1x, a1y, a2x, a2y, b2x, b2y), point_segment_dist2(b1x, b1y, a2x, a2y, b2x, b2y),
                     point_segment_dist2(a2x, a2y, a1x, a1y, b1x, b1y), point_segment_dist2(b2x, b2y, a1x, a1y, b1x, b1y)});
}

// Largest value of (x, y) . (mx, my) over a box.
RL_INLINE double box_max_dot(double x0, double x1, double y0, double y1, double mx, double my) {
    return std::max(x0 * mx, x1 * mx) + std::max(y0 * my, y1 * my);
}

// Whether no edge inside the box [x0, x1] x [y0, y1] can pair with edge i = [a1, b1].
//
// All on the wrong side for beam 1's facing condition, all closer than the
// distance threshold (thr2: its square, <= 0 for none; the box corner
// farthest from a point is farthest along each axis), or all farther than
// near (from the box centre, less its half diagonal).  Empty boxes (inf
// bounds) are culled.
RL_INLINE bool box_culled(const double* box, double f1x, double f1y, double pmin1, double a1x, double a1y, double b1x, double b1y,
                              double thr2, double near) {
    double x0 = box[0], x1 = box[1], y0 = box[2], y1 = box[3];
    if (!(x0 <= x1)) return true;
    if (box_max_dot(x0, x1, y0, y1, f1x, f1y) < pmin1) return true;
    if (thr2 > 0) {
        double fa = sq(std::max(std::fabs(x0 - a1x), std::fabs(x1 - a1x))) + sq(std::max(std::fabs(y0 - a1y), std::fabs(y1 - a1y)));
        double fb = sq(std::max(std::fabs(x0 - b1x), std::fabs(x1 - b1x))) + sq(std::max(std::fabs(y0 - b1y), std::fabs(y1 - b1y)));
        if (std::max(fa, fb) < thr2) return true;
    }
    double cx = 0.5 * (x0 + x1), cy = 0.5 * (y0 + y1);
    double reach = near + 0.5 * std::sqrt(sq(x1 - x0) + sq(y1 - y0));
    return reach * reach < point_segment_dist2(cx, cy, a1x, a1y, b1x, b1y);
}

// Ordered edge pairs (i, j), i in [lo_row, hi_row), that can carry a locus, appended to (oi, oj).
//
// Hit 1 is a point p of edge i, hit 2 a point q of edge j, with |q - p| = D
// (min distance <= D <= max distance, within slack) and both rays reaching
// their walls from the free side.  With d = q - p = R(theta) w the facing
// conditions read d . m1[i] >= 0 and d . m2[j] >= 0 (m1, m2: the free-side
// normals turned into the frame of w, see the solver), so a pair needs max
// over p, q of (q - p) . m1[i] >= 0, and the same with m2[j] (within
// face_slack).
//
// j runs over the edges whose bounding box meets edge i's box grown by D
// (inclusive); blocks of grid cells, then cells, whose edges all fail the
// distance or the first facing condition are skipped whole.  Pairs come
// sorted by (i, j).
static void candidate_pairs(Points a, Points b, double D, double slack, Points m1, Points m2, double face_slack, GridView g,
                            int64_t lo_row, int64_t hi_row, std::vector<int64_t>& oi, std::vector<int64_t>& oj) {
    const int64_t blk = EdgeGrid::BLOCK;
    std::vector<int64_t> seen_v(static_cast<size_t>(a.n), -1);
    int64_t* seen = seen_v.data();
    double thr = D - slack;
    double thr2 = thr > 0 ? thr * thr : -1.0;
    double near = D + slack;
    for (int64_t i = lo_row; i < hi_row; ++i) {
        double a1x = a.x(i), a1y = a.y(i), b1x = b.x(i), b1y = b.y(i);
        // Grown by D plus the slack: walls exactly D apart (a rounding-level tangency) must meet.
        double xlo = std::min(a1x, b1x) - D - slack;
        double xhi = std::max(a1x, b1x) + D + slack;
        double ylo = std::min(a1y, b1y) - D - slack;
        double yhi = std::max(a1y, b1y) + D + slack;
        double f1x = m1.x(i), f1y = m1.y(i);
        double pmin1 = std::min(a1x * f1x + a1y * f1y, b1x * f1x + b1y * f1y) - face_slack;
        size_t first = oj.size();
        int64_t ix0 = g.col(xlo), ix1 = g.col(xhi);
        int64_t iy0 = g.row(ylo), iy1 = g.row(yhi);
        for (int64_t by = iy0 / blk; by <= iy1 / blk; ++by) {
            for (int64_t bx = ix0 / blk; bx <= ix1 / blk; ++bx) {
                // A block of cells whose edges all fail is skipped whole; then cell by cell.
                if (box_culled(&g.block_boxes[4 * (by * g.blocks_x + bx)], f1x, f1y, pmin1, a1x, a1y, b1x, b1y, thr2, near)) continue;
                int64_t cy1 = std::min(iy1, by * blk + blk - 1), cx1 = std::min(ix1, bx * blk + blk - 1);
                for (int64_t iy = std::max(iy0, by * blk); iy <= cy1; ++iy) {
                    for (int64_t ix = std::max(ix0, bx * blk); ix <= cx1; ++ix) {
                        int64_t c = iy * g.nx + ix;
                        if (g.start[c] == g.start[c + 1]) continue;
                        if (box_culled(&g.cell_boxes[4 * c], f1x, f1y, pmin1, a1x, a1y, b1x, b1y, thr2, near)) continue;
                        for (int64_t s = g.start[c], s_end = g.start[c + 1]; s < s_end; ++s) {
                            int64_t j = g.items[s];
                            if (seen[j] == i) continue;
                            seen[j] = i;
                            double a2x = a.x(j), a2y = a.y(j), b2x = b.x(j), b2y = b.y(j);
                            if (std::max(a2x, b2x) < xlo || std::min(a2x, b2x) > xhi || std::max(a2y, b2y) < ylo || std::min(a2y, b2y) > yhi)
                                continue;
                            // Facing, beam 1 then beam 2.
                            if (std::max(a2x * f1x + a2y * f1y, b2x * f1x + b2y * f1y) < pmin1) continue;
                            double f2x = m2.x(j), f2y = m2.y(j);
                            if (std::max(a2x * f2x + a2y * f2y, b2x * f2x + b2y * f2y) -
                                    std::min(a1x * f2x + a1y * f2y, b1x * f2x + b1y * f2y) <
                                -face_slack)
                                continue;
                            // Distance range (squares: the slack dwarfs their rounding).
                            if (thr2 > 0) {
                                double far = std::max({sq(a1x - a2x) + sq(a1y - a2y), sq(a1x - b2x) + sq(a1y - b2y),
                                                       sq(b1x - a2x) + sq(b1y - a2y), sq(b1x - b2x) + sq(b1y - b2y)});
                                if (far < thr2) continue;
                            }
                            if (segment_dist2(a1x, a1y, b1x, b1y, a2x, a2y, b2x, b2y) > near * near) continue;
                            oi.push_back(i);
                            oj.push_back(j);
                        }
                    }
                }
            }
        }
        std::sort(oj.begin() + static_cast<std::ptrdiff_t>(first), oj.end());
    }
}

void bind_pairs(nb::module_& m) {
    using namespace nb::literals;
    m.def(
        "candidate_pairs",
        [](Mat2 a, Mat2 b, double D, double slack, Mat2 m1, Mat2 m2, double face_slack, const EdgeGrid& grid, int64_t lo_row,
           int64_t hi_row) {
            int64_t n = rows(a);
            require(rows(b) == n && rows(m1) == n && rows(m2) == n, "candidate_pairs: a, b, m1 and m2 need one row per edge");
            require(grid.n_edges == n, "candidate_pairs: the grid indexes another set of edges");
            require(0 <= lo_row && lo_row <= hi_row && hi_row <= n, "candidate_pairs: rows out of range");
            std::vector<int64_t> oi, oj;
            {
                nb::gil_scoped_release unlocked;
                size_t guess = static_cast<size_t>(16 * (hi_row - lo_row) + 64);
                oi.reserve(guess);
                oj.reserve(guess);
                candidate_pairs(Points(a), Points(b), D, slack, Points(m1), Points(m2), face_slack, grid.view(), lo_row, hi_row, oi, oj);
            }
            return nb::make_tuple(to_numpy(std::move(oi)), to_numpy(std::move(oj)));
        },
        "a"_a, "b"_a, "D"_a, "slack"_a, "m1"_a, "m2"_a, "face_slack"_a, "grid"_a, "lo_row"_a, "hi_row"_a,
        "Ordered edge pairs (i, j), i in [lo_row, hi_row), that can carry a locus, sorted by (i, j).");
}

}  // namespace rangeloc
