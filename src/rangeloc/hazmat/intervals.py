"""Interval algebra on many parameter ranges at once.

An *interval set* is three flat arrays ``(group, lo, hi)`` sorted by group
then lo, disjoint within a group.  Groups are independent problems (one per
candidate locus); the operations below treat all groups in one vectorised
pass by shifting group g's values by ``g * span`` so that groups never mix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import tolerance as tol


@dataclass
class IntervalSet:
    group: np.ndarray  # int, (m,)
    lo: np.ndarray  # float, (m,)
    hi: np.ndarray  # float, (m,)

    def __len__(self) -> int:
        return len(self.group)

    def take(self, mask_or_index) -> "IntervalSet":
        return IntervalSet(self.group[mask_or_index], self.lo[mask_or_index], self.hi[mask_or_index])

    @staticmethod
    def empty() -> "IntervalSet":
        return IntervalSet(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))


def breakpoints(lo: np.ndarray, hi: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """Sorted breakpoints per row: lo, the roots inside (lo, hi), hi.

    ``roots`` is (n, m), NaN-padded; roots are mapped into [lo, lo + 2*pi)
    by the caller when the parameter is an angle.  Returns (n, m + 2) with
    absent entries set to hi (they make zero-length pieces, ignored later).
    """
    r = np.where((roots > lo[:, None]) & (roots < hi[:, None]), roots, hi[:, None])
    bp = np.concatenate([lo[:, None], r, hi[:, None]], axis=1)
    bp.sort(axis=1)
    return bp


def midpoints(bp: np.ndarray) -> np.ndarray:
    return 0.5 * (bp[:, 1:] + bp[:, :-1])


def runs(bp: np.ndarray, keep: np.ndarray, rows: np.ndarray | None = None) -> IntervalSet:
    """Merge kept pieces between consecutive breakpoints into maximal intervals.

    Parameters
    ----------
    bp : (n, m + 1) sorted breakpoints.
    keep : (n, m) bool, status of the piece between bp[:, s] and bp[:, s + 1].
    rows : (n,) group id of each row (default 0..n-1).

    Pieces shorter than ``tolerance.MIN_PIECE`` carry no status and never
    split a run.
    """
    n, m = keep.shape
    if rows is None:
        rows = np.arange(n)
    lo = bp[:, :-1]
    hi = bp[:, 1:]
    real = (hi - lo) > tol.MIN_PIECE
    sel = real & keep
    row_id = np.broadcast_to(np.arange(n)[:, None], (n, m))
    # Flatten the non-degenerate pieces, kept or not, in row-major order.
    flat = real.ravel()
    r = row_id.ravel()[flat]
    l = lo.ravel()[flat]
    h = hi.ravel()[flat]
    k = sel.ravel()[flat]
    if not k.any():
        return IntervalSet.empty()
    # A run starts at a kept piece whose predecessor is not kept or is in another row.
    prev_k = np.concatenate([[False], k[:-1]])
    prev_r = np.concatenate([[-1], r[:-1]])
    start = k & (~prev_k | (prev_r != r))
    next_k = np.concatenate([k[1:], [False]])
    next_r = np.concatenate([r[1:], [-1]])
    end = k & (~next_k | (next_r != r))
    g = np.asarray(rows)[r]
    return IntervalSet(g[start], l[start], h[end])


def wrap_circle(s: IntervalSet, period: float = 2 * np.pi) -> IntervalSet:
    """Join, in each group, a run ending at ``period`` with one starting at 0.

    Input intervals lie in [0, period]; the joined interval becomes
    [lo_last, period + hi_first], so that lo < hi <= lo + period holds.
    """
    if len(s) == 0:
        return s
    g, lo, hi = s.group, s.lo, s.hi
    first = np.concatenate([[True], g[1:] != g[:-1]])
    last = np.concatenate([g[1:] != g[:-1], [True]])
    eps = tol.MIN_PIECE * 10
    starts0 = first & (lo <= eps)
    ends_p = last & (hi >= period - eps)
    # Group has both a run starting at 0 and a (different) run ending at period.
    first_idx = np.flatnonzero(first)
    last_idx = np.flatnonzero(last)
    join = starts0[first_idx] & ends_p[last_idx] & (first_idx != last_idx)
    lo = lo.copy()
    hi = hi.copy()
    keep = np.ones(len(g), dtype=bool)
    fi = first_idx[join]
    li = last_idx[join]
    hi[li] = period + hi[fi]
    keep[fi] = False
    # A single run covering the whole circle is [0, period].
    out = IntervalSet(g[keep], lo[keep], hi[keep])
    order = np.lexsort((out.lo, out.group))
    return out.take(order)


def subtract_union(base_group: np.ndarray, base_lo: np.ndarray, base_hi: np.ndarray, blocked: IntervalSet) -> IntervalSet:
    """Per group: the single base interval minus the union of its blocked intervals.

    ``base_*`` are indexed by group id (one interval per group, arrays of
    length n_groups; ``base_group`` is ``arange``).  Blocked intervals may
    overlap and lie anywhere; they are clipped to their base interval.
    """
    n = len(base_lo)
    if n == 0:
        return IntervalSet.empty()
    span = float(np.max(base_hi - base_lo)) + 4 * np.pi + 1.0
    origin = base_lo  # shift each group to its own window
    off = np.arange(n) * span
    if len(blocked):
        g = blocked.group
        blo = np.maximum(blocked.lo, base_lo[g]) - origin[g] + off[g]
        bhi = np.minimum(blocked.hi, base_hi[g]) - origin[g] + off[g]
        ok = bhi > blo
        blo, bhi, g = blo[ok], bhi[ok], g[ok]
        order = np.argsort(blo, kind="stable")
        blo, bhi, g = blo[order], bhi[order], g[order]
        # Union of overlapping intervals: a new run starts where lo exceeds every earlier hi.
        cummax = np.maximum.accumulate(bhi) if len(bhi) else bhi
        new = np.concatenate([[True], blo[1:] > cummax[:-1]]) if len(blo) else np.zeros(0, bool)
        run_id = np.cumsum(new) - 1
        ulo = blo[new]
        uhi = np.zeros(len(ulo))
        np.maximum.at(uhi, run_id, bhi) if len(ulo) else None
        uhi = np.maximum(uhi, ulo)
    else:
        ulo = uhi = np.zeros(0)
    blo_all = off  # base lo shifted
    bhi_all = base_hi - origin + off
    starts = np.sort(np.concatenate([blo_all, uhi]))
    ends = np.sort(np.concatenate([ulo, bhi_all]))
    keep = (ends - starts) > tol.MIN_PIECE
    starts, ends = starts[keep], ends[keep]
    grp = np.floor((starts + 0.5 * (ends - starts)) / span).astype(np.int64)
    grp = np.clip(grp, 0, n - 1)
    lo = starts - off[grp] + origin[grp]
    hi = ends - off[grp] + origin[grp]
    return IntervalSet(base_group[grp], lo, hi)


def merge_adjacent(s: IntervalSet) -> IntervalSet:
    """Join intervals of the same group that touch (gap <= ``tolerance.MIN_PIECE``).

    Input sorted by group then lo (as produced per sub-piece in order).
    """
    if len(s) < 2:
        return s
    order = np.lexsort((s.lo, s.group))
    g, lo, hi = s.group[order], s.lo[order], s.hi[order]
    join = (g[1:] == g[:-1]) & (lo[1:] - hi[:-1] <= 10 * tol.MIN_PIECE)
    start = np.concatenate([[True], ~join])
    run = np.cumsum(start) - 1
    out_hi = np.full(int(run[-1]) + 1, -np.inf)
    np.maximum.at(out_hi, run, hi)
    return IntervalSet(g[start], lo[start], out_hi)
