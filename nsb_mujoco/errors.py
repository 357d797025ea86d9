"""The project's error for bad input: scenario files, overrides, controller options."""


class ScenarioError(ValueError):
    """A scenario file, a ``--set`` override or a controller option is invalid.

    The message is one line naming the source, the key path and what was expected.
    """
