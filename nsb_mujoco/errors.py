"""The project's error for bad input: scenario files, overrides, controller options."""


class ScenarioError(ValueError):
    """A scenario file, a ``--set`` override or a controller option is invalid.

    The message is one line naming the source, the key path and what was expected.
    """


class OutputError(Exception):
    """An output file could not be written (a full disk, a permission lost mid-run). The message is one line
    naming the file; nothing is left under that name but its previous complete content, if any."""


def one_line(err: BaseException) -> str:
    """An exception as one line: its type, the first line of its message and where it was raised (the
    innermost frame's file and line), e.g. ``RuntimeError: boom (at mine.py:12)``."""
    import traceback
    from pathlib import Path

    message = f"{type(err).__name__}: {err}".splitlines()[0] if str(err) else type(err).__name__
    frames = traceback.extract_tb(err.__traceback__)
    if frames:
        message += f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})"
    return message
