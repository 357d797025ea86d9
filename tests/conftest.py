import os
import signal
import sys
from pathlib import Path

# pytest started as a background job of a non-interactive shell (`cmd &`) has SIGINT ignored, and every
# process it starts would inherit that: the tests that interrupt a bench or a study need Ctrl-C to reach
# them. A handler (unlike SIG_IGN) is reset to the default at exec, so the children get Python's own.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/oracle and tests/rows import as oracle, rows

import mujoco  # noqa: E402

# MuJoCo's own warning handler prints each warning and appends it to MUJOCO_LOG.TXT in the working
# directory (the repository, for most tests); the loop reads MuJoCo's warning counters instead
mujoco.set_mju_user_warning(lambda message: None)
