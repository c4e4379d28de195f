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
