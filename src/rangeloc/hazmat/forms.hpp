// A candidate piece's beam as two "forms", origin O and hit H, each a
// 6-tuple (F0x, F0y, F1x, F1y, F2x, F2y): for arcs F(t) = F0 + cos t F1 +
// sin t F2 (t the heading); for segments F(s) = F0 + s F1 (F2 unused).
// Pieces come as rows of geo: (center, u, v) for arcs, (p0, tau, theta, 0)
// for segments.
#pragma once

#include "common.hpp"

namespace rangeloc {

using Form = std::array<double, 6>;

// Beam k's origin and hit forms over piece row g (body-frame origin s, hit point g).
inline void beam_forms(bool periodic, const double* geo, double sx, double sy, double gx, double gy, Form& O, Form& H) {
    if (periodic) {
        double cx = geo[0], cy = geo[1], ux = geo[2], uy = geo[3], vx = geo[4], vy = geo[5];
        // R(theta) w = cos w + sin perp(w): w and perp(w) join the basis.
        O = {cx, cy, ux + sx, uy + sy, vx - sy, vy + sx};
        H = {cx, cy, ux + gx, uy + gy, vx - gy, vy + gx};
    } else {
        double p0x = geo[0], p0y = geo[1], tx = geo[2], ty = geo[3], th = geo[4];
        double c = std::cos(th), s = std::sin(th);
        O = {p0x + (c * sx - s * sy), p0y + (s * sx + c * sy), tx, ty, 0.0, 0.0};
        H = {p0x + (c * gx - s * gy), p0y + (s * gx + c * gy), tx, ty, 0.0, 0.0};
    }
}

// Point of form F at parameter t (ct, st: cos t, sin t for arcs).
RL_INLINE std::pair<double, double> form_at(bool periodic, const Form& F, double t, double ct, double st) {
    if (periodic) return {F[0] + ct * F[2] + st * F[4], F[1] + ct * F[3] + st * F[5]};
    return {F[0] + F[2] * t, F[1] + F[3] * t};
}

}  // namespace rangeloc
