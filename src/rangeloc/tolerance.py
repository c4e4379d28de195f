"""The tolerance policy of rangeloc, in one place.

Every comparison against a tolerance in the library goes through the constants
below, so that the policy can be read (and changed) here alone.

Principles
----------
* Interval end points (where a locus starts or stops) are computed as roots of
  trigonometric or linear polynomials, never by sampling.  Degree-1 roots are
  in closed form (``TANGENT_RATIO`` decides a rounding-level tangency);
  degree-2 roots come from a proven isolation on the half-angle quartic
  (exact Taylor bounds for exclusion and monotonicity, safeguarded Newton
  steps to rounding accuracy, ``ROUNDING``), see
  :func:`rangeloc.hazmat.kernels.isolate_quadratic`.  A
  root finder may return *extra* candidate roots (near-tangencies, intervals
  still undecided at ``MIN_PIECE``): they are harmless, because the status of
  every open sub-interval between consecutive candidates is decided by
  evaluating the exact predicates at its midpoint.  Missing a root would be
  harmful, so every sign change is returned.
* Predicates evaluated at midpoints are far from their zero set, so they use
  tiny *relative* slacks only to absorb rounding (``RAY_PARAM``,
  ``COLLINEAR``).
* Candidate filters (which edges can block a piece, which edge pairs can carry
  a locus) only ever drop what provably cannot matter; their boxes are grown
  by ``BOX_MARGIN`` so that rounding never drops a candidate.
* Lengths are in metres, angles in radians.  Map-dependent scales are
  derived from the workspace's size (``Workspace.scale``).
"""

from __future__ import annotations

#: Two edge normals whose cross product (sine of the angle between the
#: supporting lines) is below this, plus both edges' direction uncertainty
#: (``DIRECTION_ULPS`` ulps of their coordinates over their length: a 0.3 m
#: edge at 1e4 m from the origin has a direction known only to ~1e-11), are
#: treated as parallel: the locus is then a set of straight segments instead
#: of an ellipse (whose centre would sit absurdly far away).
PARALLEL_SIN = 1e-12
DIRECTION_ULPS = 64

#: (Companion-matrix root finding, kept as an independent cross-check of the
#: root isolation in the tests.)  A complex root z of the half-angle
#: polynomial is accepted as a real angle when | |z| - 1 | is below this; it
#: is then polished on the real form.  Near-double roots split off the unit
#: circle by about sqrt(machine eps).
ROOT_ACCEPT = 1e-5

#: (Same cross-check.)  Newton polishing steps applied to every accepted root.
ROOT_POLISH_STEPS = 3

#: Sub-intervals shorter than this (radians, or metres along a segment locus,
#: relative to the workspace scale) carry no midpoint test; they are merged
#: into their neighbours' status.
MIN_PIECE = 1e-13

#: A blocker intersecting a ray at parameter u (0 at the origin, 1 at the hit
#: point) blocks it when RAY_PARAM < u < 1 - RAY_PARAM; its intersection with
#: the blocker's segment is inclusive within RAY_PARAM at both end points (a
#: ray touching a vertex stops there).
RAY_PARAM = 1e-10

#: A degree-1 equation ``a cos + b sin + c = 0`` with |c| / hypot(a, b) up to
#: 1 + TANGENT_RATIO is a rounding-level tangency: it gets a double root.
TANGENT_RATIO = 1e-12

#: A blocker is collinear with a ray (and blocks it when it overlaps the ray's
#: interior) when both the sine of their angle and the blocker's distance from
#: the ray's line are below this, relative to the lengths involved.
COLLINEAR = 1e-12

#: Relative size of double-precision rounding noise.  A trigonometric
#: polynomial whose value is within 2 * ROUNDING * (sum of |coefficients|) of
#: zero is at a root (nothing more to gain); Newton iteration stops at steps
#: below ROUNDING * (1 + |theta|).
ROUNDING = 4e-16

#: Kept pieces shorter than this (radians, or metres relative to the
#: workspace scale) are verified like isolated poses (origins in free space,
#: readings reproduced by ray casting, at mid-piece): rounding can leave a
#: sliver that is not a locus -- a ray entering exactly through the vertex it
#: hits (a single invalid pose, widened to ~1e-10), or an ill-conditioned
#: ellipse over 1e-13 rad far from the origin.  Longer pieces need no check:
#: unblocked rays that reach their walls from the free side start in free
#: space and read what they should.
SLIVER = 1e-7

#: A piece is dead when a single blocker's exactly computed blocked run covers
#: it up to this fraction of its length at either end.
COVER_REL = 1e-12

#: Candidate boxes (the region a piece's rays sweep, the paths of their end
#: points) are grown by this, relative to the workspace scale, so that
#: rounding never drops a candidate edge.
BOX_MARGIN = 1e-9

#: A reading is reproduced by a pose when the ray-cast distance equals it
#: within this relative tolerance, plus ``DIRECTION_ULPS`` ulps of the
#: coordinates divided by the sine of the ray's incidence on its wall (used
#: when *verifying* isolated poses).
READING_REL = 1e-7

#: A trigonometric equation whose coefficients are all below this (relative
#: to their natural scale) is treated as identically zero: the constraint holds
#: for every angle (continuum answers, degenerate rigs).
IDENTICALLY_ZERO = 1e-10

#: Newton polishing of isolated three-reading poses stops at this step size.
POSE_POLISH = 1e-15

#: Bounded-noise cells are grown by this, relative to the larger of the map's
#: scale and its largest coordinate, and an edge must clear a cell by as much
#: to prove that it blocks every pose of the cell: rounding of the cells'
#: construction never shrinks them.
NOISE_MARGIN = 1e-11
