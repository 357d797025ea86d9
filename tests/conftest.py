import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/oracle and tests/rows import as oracle, rows

import mujoco  # noqa: E402

# MuJoCo's own warning handler prints each warning and appends it to MUJOCO_LOG.TXT in the working
# directory (the repository, for most tests); the loop reads MuJoCo's warning counters instead
mujoco.set_mju_user_warning(lambda message: None)
