"""The ``nsb-mujoco`` command line. Exit status: 0 success, 1 a run failed or diverged, 2 bad usage or input.

Only this package parses arguments and prints. ``parser`` builds the parser; each command is a module (``run``,
``bench``, ``render``, ``tune``, ``listing``) with what it alone prints; ``printing`` holds what several print
(the progress bar, tables within TABLE_WIDTH columns, the compile notice), ``common`` the exit statuses and the
checks of input the commands share.
"""

from __future__ import annotations

import sys

from .. import __version__
from ..errors import OutputError, ScenarioError
from . import bench, listing, render, run, tune
from .common import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_FAILED
from .parser import _parser

# the names tests and docs reach as cli.NAME, from the modules that hold them now
from .bench import _failure_lines  # noqa: F401
from .printing import TABLE_WIDTH, _CompileNotice, _print_table  # noqa: F401

# what this package imports at its top (its modules included) is all that `nsb-mujoco --version` loads: none of
# numpy, numba, MuJoCo or Gymnasium (each command imports what it uses)

COMMANDS = {"run": run._cmd_run, "bench": bench._cmd_bench, "render": render._cmd_render,
            "list": listing._cmd_list, "tune": tune._cmd_tune}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv == ["--version"]:  # at once: building the parser imports the controllers' registry (numba)
        print(f"nsb-mujoco {__version__}")
        return EXIT_OK
    args = _parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ScenarioError as err:
        print(f"nsb-mujoco: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OutputError as err:  # a full disk, a permission lost mid-run: what was written before stays whole
        print(f"nsb-mujoco: error: {err}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except KeyboardInterrupt:
        print("nsb-mujoco: interrupted", file=sys.stderr)
        return 130
    except ValueError:
        if not getattr(sys.stdout, "closed", False):
            raise
        # a controller's code closed standard output (run's controllers run in this process): the files are
        # written, the summary cannot be printed
        print("nsb-mujoco: error: standard output was closed during the command (by the controller's code?): "
              "its files are written, its summary is not printed", file=sys.stderr)
        return EXIT_RUN_FAILED
    except BrokenPipeError:  # the reader of stdout left (`nsb-mujoco list | head`): every file is written already
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so that Python's exit flush is quiet
        return EXIT_OK
