"""Ali (2006), Table 5.1: chapter 5, Scenario 1: the 2-link arm on a differential-drive platform.

Reproduces the published run (every variant: thesis and wheeled) in the kinematic reference and in
MuJoCo physics and prints the verdicts:  python experiments/table_5_1.py [OUT]
"""

import sys

from lyapmj.studies.validate import reproduce

if __name__ == "__main__":
    reproduce("diffdrive-1", sys.argv[1] if len(sys.argv) > 1 else "results")
