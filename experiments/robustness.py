"""The robustness study (lyapmj.studies.robustness): for every thesis scenario, how far
each claim that holds in physics survives a push on the end effector, an
observation delay and white noise on what the controller reads.

    python experiments/robustness.py [--budget N] [--duration T] [SCENARIO ...]

writes results/robustness/ (robustness.md, robustness.json, and a folder per
search with its counterexample) and prints the table.
"""

import argparse
from pathlib import Path

from lyapmj.studies import robustness


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenarios", nargs="*", help="built-in names (default: every one)")
    p.add_argument("--budget", type=int, default=8, help="runs per search (default 8)")
    p.add_argument("--duration", type=float, default=None, help="time units per run (default: each scenario's)")
    p.add_argument("--out", default="results/robustness")
    a = p.parse_args()
    robustness.study(Path(a.out), a.scenarios or None, budget=a.budget, duration=a.duration)
    print((Path(a.out) / "robustness.md").read_text())


if __name__ == "__main__":
    main()
