"""Regenerate the README's figures: ``docs/figure1.png`` and ``docs/local.png``.

Run from anywhere with rangeloc installed::

    python docs/make_figures.py

``figure1.png`` is the combined sheet of the seed paper's Figure 1, recomputed
with the solver (``rangeloc figure1`` writes it and the five single panels);
``local.png`` is the paper's local view for alpha = 60 degrees, d1 = 1 m,
d2 = 1.5 m and L2: y = 2x (``rangeloc local --alpha 60 --d1 1 --d2 1.5
--slope 2``).  Both are kept below 300 KB.
"""

from __future__ import annotations

import math
from pathlib import Path

from rangeloc.local import local_view
from rangeloc.plot import figure1_sheet, plot_local

DOCS = Path(__file__).resolve().parent
LIMIT = 300 * 1024  # bytes: the PNGs live in the repository


def main() -> int:
    sheet = figure1_sheet(DOCS / "figure1.png", dpi=130, size=(15, 3.55))
    local = DOCS / "local.png"
    plot_local(local_view(math.radians(60.0), 1.0, 1.5, slope=2.0), local, dpi=110, size=(7, 7))
    for path in (sheet, local):
        size = path.stat().st_size
        print(f"{path}  {size / 1024:.0f} KB")
        if size > LIMIT:
            raise SystemExit(f"{path} is {size / 1024:.0f} KB, over the {LIMIT // 1024} KB budget")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
