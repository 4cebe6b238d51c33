"""`python -m knead_camera` (services/camera/knead-camera sets the path and runs this)."""

import os
import sys

# One BLAS thread, set before numpy loads: the pipeline's matrix products are small, and
# OpenBLAS's worker threads spin-wait between them. Measured with --source sim against
# knead-sim: 7.1 s of CPU in 8.5 s with the default (2 threads on this 2-core machine),
# 1.0 s with one. The CPU belongs to the sim and the planner.
for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

here = os.path.dirname(os.path.abspath(__file__))
repo = os.path.dirname(os.path.dirname(os.path.dirname(here)))
for p in (os.path.dirname(here), os.path.join(repo, "tools", "python")):
    if p not in sys.path:
        sys.path.insert(0, p)

from knead_camera.service import main  # noqa: E402

sys.exit(main())
