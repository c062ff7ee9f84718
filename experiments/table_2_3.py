"""Ali (2006), Table 2.3: the 3-link arm sliding along a vertical wall (sections 2.6-2.7).

Reproduces the published run (every variant) in the kinematic reference and in MuJoCo physics
and prints the verdicts:  python experiments/table_2_3.py [OUT]
"""

import sys

from lyapmj.studies.validate import reproduce

if __name__ == "__main__":
    reproduce("arm-wall", sys.argv[1] if len(sys.argv) > 1 else "results")
