"""Ali (2006), Table 4.1: two 3-link arms carrying a rigid bar (chapter 4).

Reproduces the published run (every variant) in the kinematic reference and in MuJoCo physics
and prints the verdicts:  python experiments/table_4_1.py [OUT]
"""

import sys

from lyapmj.studies.validate import reproduce

if __name__ == "__main__":
    reproduce("dual-arm-bar", sys.argv[1] if len(sys.argv) > 1 else "results")
