"""The README's and the guides' figures, from the command line (nothing is drawn by hand).

    python docs/make_figures.py

Kept as a name: the figures are made by ``docs/regenerate.py`` (the single entry for what the
pages quote from a run), together with the numbers the pages quote from the same runs; this runs
its groups that hold a figure (``python docs/regenerate.py --only RUN`` for each, see ``--list``).
What changes from run to run (the wall times in summary.json, the result folders' manifests, the
time series) is kept out of the committed files (:func:`regenerate.tidy`), so regenerating on one
machine leaves the tree clean.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import regenerate  # noqa: E402
from regenerate import tidy  # noqa: E402, F401  (the figures' clean-up: tests/test_resultdir.py)


def main() -> int:
    from quoted import FIGURES

    return regenerate.main([arg for figure in FIGURES for arg in ("--only", figure.run)])


if __name__ == "__main__":
    sys.exit(main())
