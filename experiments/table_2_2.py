"""Ali (2006), Table 2.2: the 3-link arm in a rectangle with a fixed circle (sections 2.2-2.5).

Reproduces the published run (every variant) in the kinematic reference and in MuJoCo physics
and prints the verdicts:  python experiments/table_2_2.py [OUT]
"""

import sys

from lyapmj.studies.validate import reproduce

if __name__ == "__main__":
    reproduce("arm-rectangle", sys.argv[1] if len(sys.argv) > 1 else "results")
