"""The command line's parser: its commands, their arguments and help, and the one-line usage error (exit 2)."""

from __future__ import annotations

import argparse

from .. import __version__
from .common import EXIT_BAD_INPUT

DESCRIPTION = ("The ``nsb-mujoco`` command line. Exit status: 0 success, 1 a run failed or diverged, 2 bad usage or "
               "input.")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse prints the usage too)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see --help)\n")


def _parser() -> argparse.ArgumentParser:
    from ..core.controllers import controller_names

    parser = _Parser(prog="nsb-mujoco", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"nsb-mujoco {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run one scenario with one controller")
    run.add_argument("scenario", help="a YAML file or a shipped scenario name (see `nsb-mujoco list`)")
    run.add_argument("--variants", metavar="FILE", help="a variants file: more named variants for --controller")
    run.add_argument("--controller", default="irpd_smc",
                     help=f"one of {', '.join(controller_names())}, or module:Class (default irpd_smc)")
    run.add_argument("--duration", type=float, help="seconds to simulate (default: the scenario's)")
    run.add_argument("--seed", type=int, help="seed of noise and random disturbances (default: the scenario's)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scenario key, e.g. --set controller.k_a=4 --set outer.R=6")
    run.add_argument("--out", help="directory for metrics.json and trajectory.npz")
    run.add_argument("--log-every", type=int, metavar="K",
                     help="store every K-th control step in trajectory.npz (default: every step while "
                          "the log stays under 64 MB); metrics always use every step")
    run.add_argument("--quiet", action="store_true", help="no progress bar and no summary")

    bench = sub.add_parser("bench", help="run controllers side by side: tables, figures, report")
    bench.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                       help="YAML files or shipped names (default: the paper suite)")
    bench.add_argument("--suite", metavar="NAME",
                       help="run a suite of scenarios (see `nsb-mujoco list`) and end with its leaderboard")
    bench.add_argument("--suites", metavar="FILE", help="a suites file to take --suite from instead of the shipped one")
    bench.add_argument("--controllers", default=None,
                       help="comma-separated controllers, variants (see `nsb-mujoco list`), module:Class, "
                            "and all: the five built-in controllers (default: the suite's controllers, which for "
                            "the paper suite are all and irpd_smc_formation; all for scenarios given by name)")
    bench.add_argument("--variants", metavar="FILE",
                       help="a variants file: named controllers with options and outer keys, beside the shipped ones")
    bench.add_argument("--seeds", type=int, default=1, help="runs per scenario and controller (default 1)")
    bench.add_argument("--first-seed", type=int, default=0, metavar="N",
                       help="run seeds N … N + seeds − 1 after each scenario's own seed (default 0; e.g. 1000 to "
                            "evaluate on seeds that tuning never saw)")
    bench.add_argument("--duration", type=float, help="seconds to simulate (default: each scenario's)")
    bench.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scenario key in every scenario")
    bench.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                       help="sweep a scenario key (repeatable: the Cartesian product runs)")
    bench.add_argument("--workers", type=int, default=0, help="local worker processes (default: one per core)")
    bench.add_argument("--timeout", type=float, default=1800.0, metavar="SECONDS",
                       help="stop a unit (a controller's seeds on a scenario) that runs longer, recording it as "
                            "error rows (default: 1800)")
    bench.add_argument("--executor", choices=("local", "ray"), default="local",
                       help="local processes (default) or a Ray cluster (the optional extra ray)")
    bench.add_argument("--address", help="with --executor ray: the cluster address (default: a local Ray instance)")
    bench.add_argument("--out", default="results",
                       help="output directory (default results/). The same bench again (scenarios, controllers, "
                            "seeds, settings, outputs) runs again there, replacing its rows; a folder holding "
                            "another bench is refused unless --resume or --overwrite")
    bench.add_argument("--resume", action="store_true", help="keep finished rows of --out and run the rest")
    bench.add_argument("--overwrite", action="store_true",
                       help="replace the bench in --out (removes the files its bench.json lists, only those)")
    bench.add_argument("--no-figures", action="store_true", help="skip the figures")
    bench.add_argument("--strict", action="store_true",
                       help="exit 1 also when a run finished but failed the task (for CI): every run must succeed")
    bench.add_argument("--save-trajectories", action="store_true",
                       help="keep each unit's full first-seed log in trajectories/ (default: what figures and "
                            "video need)")
    bench.add_argument("--video", action="store_true",
                       help="also render one tiled video per scenario (a tile per controller) into videos/")
    bench.add_argument("--quiet", action="store_true", help="no progress bar and no table")

    render = sub.add_parser("render", help="render runs as an mp4 or GIF (or one PNG frame), headless")
    render.add_argument("scenario", nargs="?",
                        help="a YAML file or a shipped scenario name (with --from: default the one in metrics.json)")
    render.add_argument("--controller",
                        help="NAME[,NAME...]: simulate each and tile them in lockstep (default irpd_smc)")
    render.add_argument("--from", dest="from_dirs", action="append", default=[], metavar="DIR",
                        help="render the run saved by `nsb-mujoco run --out DIR` instead of simulating "
                             "(repeatable: one tile each)")
    render.add_argument("--out", required=True, help="FILE.mp4 or FILE.gif (FILE.png with --still)")
    render.add_argument("--duration", type=float,
                        help="seconds to simulate and show (default: the scenario's; with --from: the whole log)")
    render.add_argument("--speed", type=float,
                        help="simulated seconds per video second (default 1, faster if the video would "
                             "last more than 30 s)")
    render.add_argument("--fps", type=float, default=30.0, help="video frames per second (default 30)")
    render.add_argument("--width", type=int, default=640, help="pixels per tile (default 640)")
    render.add_argument("--height", type=int, default=480, help="pixels per tile (default 480)")
    render.add_argument("--camera", default="auto",
                        help="auto (top for 2D, follow for 3D), top, follow, free, or a camera of the scene (iso)")
    render.add_argument("--trail", type=float, metavar="SECONDS",
                        help="trail length in simulated seconds (default: 3 s of video, i.e. 3 x speed; 0: none)")
    render.add_argument("--still", type=float, metavar="T", help="write one PNG frame at simulated time T instead")
    render.add_argument("--seed", type=int, help="seed of noise and random disturbances (default: the scenario's)")
    render.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario key, as for run")
    render.add_argument("--quiet", action="store_true", help="no progress bar and no summary")

    tune = sub.add_parser("tune", help="tune a controller's gains on scenarios (Optuna, resumable; extra tune)")
    tune.add_argument("controller", help=f"one of {', '.join(controller_names())}, or module:Class with a Gains dataclass")
    tune.add_argument("scenarios", nargs="*", metavar="SCENARIO", help="YAML files or shipped names")
    tune.add_argument("--suite", metavar="NAME", help="tune on a suite's scenarios (e.g. tune)")
    tune.add_argument("--suites", metavar="FILE", help="a suites file to take --suite from instead of the shipped one")
    tune.add_argument("--trials", type=int, default=50, help="finished trials the study should hold (default 50)")
    tune.add_argument("--seeds", type=int, default=4, help="seeds per scenario, one batch per trial (default 4)")
    tune.add_argument("--objective", choices=("score", "pareto"), default="score",
                      help="score: 10 (1 - success) + c/(1 + c), TPE (default); pareto: tracking against effort, "
                           "NSGA-II")
    tune.add_argument("--space", metavar="FILE", help="a YAML file of gain ranges overriding the controller's own")
    tune.add_argument("--duration", type=float, help="seconds to simulate (default: each scenario's)")
    tune.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                      help="override a scenario key in every scenario")
    tune.add_argument("--storage", metavar="URL",
                      help="an Optuna RDB URL for the study (default: sqlite in --out; share one URL to tune on "
                           "several machines)")
    tune.add_argument("--workers", type=int, default=1,
                      help="workers on the study: local processes or Ray tasks (default 1: reproducible)")
    tune.add_argument("--executor", choices=("local", "ray"), default="local",
                      help="local processes (default) or Ray tasks (the extra ray; every node must reach --storage)")
    tune.add_argument("--address", help="with --executor ray: the cluster address (default: a local Ray instance)")
    tune.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    tune.add_argument("--out", help="output directory (default tune/CONTROLLER)")
    tune.add_argument("--quiet", action="store_true", help="no progress bar and no summary")

    listing = sub.add_parser("list", help="list shipped scenarios, controllers and variants")
    listing.add_argument("--variants", metavar="FILE", help="also list the variants of this file")
    listing.add_argument("--suites", metavar="FILE", help="list the suites of this file instead of the shipped ones")
    return parser
