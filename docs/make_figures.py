"""Regenerate the README's figures from the command line (nothing is drawn by hand).

    python docs/make_figures.py

Runs ``haptic simulate`` and ``haptic stability`` with their defaults into docs/figures/ and
prints their output (the README quotes it).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
RUNS = [
    ["simulate", "--out", str(HERE / "figures" / "simulate"), "--force"],
    ["stability", "--model", "physical", "--kp", "20", "--out", str(HERE / "figures" / "stability"), "--force"],
]


def main() -> None:
    for args in RUNS:
        print(f"$ haptic {' '.join(args)}", flush=True)
        subprocess.run([sys.executable, "-m", "haptic_pin.cli.main", *args], check=True)
    for npz in (HERE / "figures").rglob("*.npz"):  # keep the repository light: figures only
        npz.unlink()
    for csv in (HERE / "figures").rglob("*.csv"):
        csv.unlink()


if __name__ == "__main__":
    main()
