"""PPU model benchmark: the share of a TruthSim step spent in the PPU's telemetry model (rig/thrusters.py
`ThrusterBank.ppu`), against the whole step measured in the same run (cProfile, both thrusters at full thrust).

    .venv/bin/python bench/ppu.py [--duration 60]
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rig.truth import TruthSim  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="testbed seconds to simulate (default 60)")
    args = ap.parse_args()
    sim = TruthSim(seed=1)
    sim.command_thrusters([1.0, 1.0])
    prof = cProfile.Profile()
    prof.enable()
    sim.run(args.duration)
    prof.disable()
    stats = pstats.Stats(prof)
    ppu = sum(v[3] for k, v in stats.stats.items() if k[2] == "ppu" and k[0].endswith("thrusters.py"))
    print(f"TruthSim {args.duration:g} s: {stats.total_tt * 1e3:.0f} ms under cProfile; the PPU model "
          f"{ppu * 1e3:.0f} ms, {100 * ppu / stats.total_tt:.1f} % of it")


if __name__ == "__main__":
    main()
