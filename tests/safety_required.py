"""Whether the issue-22 safety evidence fails the suite when it finds a violation:
the stateful fuzzer's short search (tests/test_safety_fuzz.py) and the fault
benchmark's targets (tests/test_safety.py).

False until the motion-authority and posture-store work is merged: the evidence
runs, and what it finds is reported as an expected failure (xfail) that names
the violation. At the merge set REQUIRED = True here (one line);
MYOHAND_SAFETY_REQUIRED=1 forces it now, to see today's failures as failures.
"""

import os

REQUIRED = True
