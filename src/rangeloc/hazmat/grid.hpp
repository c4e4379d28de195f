// The uniform grid over the edges' bounding boxes that every look-up of the
// kernels goes through (it replaced STR-tree queries: candidate sets are the
// same, every edge whose bounding box meets a query region).  Cell
// c = iy * nx + ix lists the edges items[start[c] .. start[c + 1]); per cell
// and per block of BLOCK x BLOCK cells, the bounding box of the edges listed
// there (they may reach out of the cell), which the pair search culls with.
#pragma once

#include "common.hpp"

namespace rangeloc {

// What the kernels read of a grid: plain values and pointers, passed by value
// so that the compiler knows no store of a kernel changes them.
struct GridView {
    double x0 = 0, y0 = 0, inv = 1;
    int64_t nx = 1, ny = 1;
    const int64_t* start = nullptr;       // nx * ny + 1
    const int64_t* items = nullptr;
    const double* cell_boxes = nullptr;   // (nx * ny, 4): x min, x max, y min, y max
    const double* block_boxes = nullptr;  // (blocks, 4)
    int64_t blocks_x = 1;
    // Derived once (the same values the kernels would compute at every use):
    // the cell size 1.0 / inv and the cell counts as doubles.
    double size = 1, nxf = 1, nyf = 1;

    // The column (or row) of coordinate x: clamped to [0, n - 1] (nf: n as a double); NaN goes to 0.
    static int64_t cell(double x, double x0, double inv, int64_t n, double nf) {
        double f = (x - x0) * inv;
        if (!(f > 0.0)) return 0;
        if (f >= nf) return n - 1;
        return static_cast<int64_t>(f);
    }
    static int64_t cell(double x, double x0, double inv, int64_t n) { return cell(x, x0, inv, n, static_cast<double>(n)); }
    int64_t col(double x) const { return cell(x, x0, inv, nx, nxf); }
    int64_t row(double y) const { return cell(y, y0, inv, ny, nyf); }

    // Columns [ix0, ix1] of the cells of row iy that the segment (o, f), grown
    // by pad, meets; ix0 > ix1 if none.
    std::pair<int64_t, int64_t> row_cells(double ox, double oy, double fx, double fy, double pad, int64_t iy) const {
        double ylo = std::min(oy, fy), yhi = std::max(oy, fy);
        double yb0 = std::max(ylo, (iy == 0 ? -INF : y0 + iy * size) - pad);
        double yb1 = std::min(yhi, (iy == ny - 1 ? INF : y0 + (iy + 1) * size) + pad);
        if (yb0 > yb1) return {1, 0};
        double xa, xb;
        if (oy == fy) {
            xa = ox;
            xb = fx;
        } else {
            double slope = (fx - ox) / (fy - oy);
            xa = ox + (yb0 - oy) * slope;
            xb = ox + (yb1 - oy) * slope;
        }
        return {col(std::min(xa, xb) - pad), col(std::max(xa, xb) + pad)};
    }
};

class EdgeGrid {
public:
    // Cells per edge, about: the grid has CELLS_PER_EDGE * n_edges cells.
    static constexpr double CELLS_PER_EDGE = 1.0;
    // Cells per side of the blocks that the pair search culls first.
    static constexpr int64_t BLOCK = 8;
    // Cells per side, at most.
    static constexpr int64_t MAX_CELLS = 4096;

    double x0 = 0, y0 = 0, inv = 1;
    int64_t nx = 1, ny = 1;
    int64_t n_edges = 0;
    std::vector<int64_t> start;        // nx * ny + 1
    std::vector<int64_t> items;
    std::vector<double> cell_boxes;    // (nx * ny, 4): x min, x max, y min, y max
    std::vector<double> block_boxes;   // (blocks_x * blocks_y, 4)
    int64_t blocks_x = 1, blocks_y = 1;

    // The grid of the edges [a[e], b[e]].
    EdgeGrid(Points a, Points b);

    GridView view() const {
        return {x0, y0, inv, nx, ny, start.data(), items.data(), cell_boxes.data(), block_boxes.data(), blocks_x,
                1.0 / inv, static_cast<double>(nx), static_cast<double>(ny)};
    }
    int64_t col(double x) const { return GridView::cell(x, x0, inv, nx); }
    int64_t row(double y) const { return GridView::cell(y, y0, inv, ny); }
};

}  // namespace rangeloc
