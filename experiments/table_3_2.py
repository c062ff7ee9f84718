"""Ali (2006), Table 3.2: the 3-link arm beside a moving circle (chapter 3).

Reproduces the published run (every variant) in the kinematic reference and in MuJoCo physics
and prints the verdicts:  python experiments/table_3_2.py [OUT]
"""

import sys

from lyapmj.studies.validate import reproduce

if __name__ == "__main__":
    reproduce("arm-moving-obstacle", sys.argv[1] if len(sys.argv) > 1 else "results")
