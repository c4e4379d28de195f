// Row-wise entry point of the degree-2 root isolation (for the tests and for
// callers outside the kernels).
#include "roots.hpp"

namespace rangeloc {

// isolate_quadratic over rows of coefficients (n, 5): roots (n, EVENT_CAP), NaN-padded, sorted.
static std::vector<double> isolate_quadratic_rows(const double* coef, const double* lo, const double* hi, int64_t n_rows) {
    std::vector<double> out(static_cast<size_t>(n_rows * EVENT_CAP), NaN);
    RootScratch scr;
    for (int64_t r = 0; r < n_rows; ++r) {
        const double* k = coef + 5 * r;
        double m = 0.5 * (lo[r] + hi[r]);
        int64_t cnt = isolate_quadratic(k[0], k[1], k[2], k[3], k[4], lo[r], hi[r], std::cos(m), std::sin(m), TOL.min_piece, TOL.rounding,
                                        scr, 0, EVENT_CAP);
        insertion_sort(scr.out, cnt);
        std::copy(scr.out, scr.out + cnt, out.begin() + r * EVENT_CAP);
    }
    return out;
}

void bind_roots(nb::module_& m) {
    using namespace nb::literals;
    m.attr("EVENT_CAP") = EVENT_CAP;
    m.attr("QUAD_WIDTH") = QUAD_WIDTH;
    m.attr("MAX_DEPTH") = MAX_DEPTH;
    m.attr("QUARTIC_SPAN") = QUARTIC_SPAN;
    m.def(
        "isolate_quadratic_rows",
        [](Mat coef, Vec lo, Vec hi) {
            int64_t n = static_cast<int64_t>(coef.shape(0));
            require(coef.shape(1) == 5 && len(lo) == n && len(hi) == n, "isolate_quadratic_rows: coef (n, 5), lo and hi (n,)");
            std::vector<double> out;
            {
                nb::gil_scoped_release unlocked;
                out = isolate_quadratic_rows(coef.data(), lo.data(), hi.data(), n);
            }
            return to_numpy(std::move(out), {static_cast<size_t>(n), static_cast<size_t>(EVENT_CAP)});
        },
        "coef"_a, "lo"_a, "hi"_a, "Sign-changing roots (and tangency candidates) of each row's degree-2 polynomial in [lo, hi].");
    m.def(
        "linear_roots",
        [](double a, double b, double c) { return linear_roots(a, b, c, TOL.tangent); }, "a"_a, "b"_a, "c"_a,
        "Roots of a cos t + b sin t + c = 0 in [0, 2 pi] (NaN where absent).");
}

}  // namespace rangeloc
