"""What the commands share: the exit statuses and the checks of their input made before anything runs (plug-in
controllers importable, output folders absolute, --suite or scenarios), and MuJoCo's printed warnings muted."""

from __future__ import annotations

from ..errors import ScenarioError

EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _check_plugins(flag: str, names) -> None:
    """Import each module:Class among ``names`` (what ``flag`` gave) before anything runs: one that cannot be
    imported is one line naming the flag, and where its module is not found at all, how to make it importable
    (the command runs from an installed script: the working directory is not on Python's path)."""
    import importlib.util

    from ..core.controllers import controller_class
    from ..envs.learned import is_policy

    for name in names:
        if ":" not in name or is_policy(name):  # a saved policy: checked with its scenario (envs.learned)
            continue
        try:
            controller_class(name)
        except ScenarioError as err:
            top = name.partition(":")[0].split(".")[0]
            try:
                missing = importlib.util.find_spec(top) is None
            except (ImportError, ValueError):
                missing = True
            hint = (f"; no module {top} on Python's path: install it, or put the folder that holds {top}/ (or "
                    f"{top}.py) on PYTHONPATH, e.g. PYTHONPATH=. nsb-mujoco … from that folder") if missing else ""
            raise ScenarioError(f"{flag}: {err}{hint}") from None


def _mute_mujoco_warnings() -> None:
    """MuJoCo prints each warning (and appends it to MUJOCO_LOG.TXT in the working directory). The closed
    loop reads MuJoCo's warning counters instead and marks the run diverged with MuJoCo's text as the
    reason, which the summary, metrics.json and results.csv show; so the command drops the print."""
    import mujoco

    mujoco.set_mju_user_warning(lambda message: None)


def _absolute(path):
    """An --out as an absolute path (None stays None; an empty one is left for the check that names it)."""
    import os

    return os.path.abspath(path) if path is not None and str(path).strip() else path


def _scenarios_of(args, suite_name):
    """The scenarios a command's SCENARIO... or --suite NAME [--suites FILE] names (suite_name: the suite to read,
    None for the positional scenarios)."""
    from ..suites import suite

    if args.suite is not None and args.scenarios:
        raise ScenarioError("--suite: give a suite or scenarios, not both")
    if args.suites is not None and args.suite is None:
        raise ScenarioError("--suites: names a file to take --suite from; give --suite NAME too")
    return suite(suite_name, args.suites).scenarios if suite_name else args.scenarios
