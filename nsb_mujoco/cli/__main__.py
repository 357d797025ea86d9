"""``python -m nsb_mujoco.cli``: the ``nsb-mujoco`` command."""

import sys

from . import main

if __name__ == "__main__":  # importing this module (pkgutil.walk_packages does) runs nothing
    sys.exit(main())
