"""The exceptions of tissue_ecs. Every engine error reaches Python as one of these, with the
engine's message as its text."""


class TissueError(Exception):
    """Base class of every tissue_ecs error."""

    def __init__(self, message, **details):
        super().__init__(message)
        self.message = message
        for k, v in details.items():
            setattr(self, k, v)


class SceneError(TissueError):
    """A scene that cannot be loaded, edited or run: no such file or shipped scene, a bad
    `set`, an invalid field, or an unstable step. `file`, `line`, `column` and `field` locate
    the first problem (None where they do not apply); `errors` lists every field error as
    dicts with those keys and `message`."""

    def __init__(self, message, file=None, line=None, column=None, field=None, errors=(),
                 report=None):
        super().__init__(message, file=file, line=line, column=column, field=field,
                         errors=list(errors), report=report)


class RunError(TissueError):
    """A run that cannot start, resume or go on: not a run directory, a run already there, a
    fault during the run (`report` then holds the run's report; everything written before the
    fault stays readable), or a Python probe that failed."""

    def __init__(self, message, report=None):
        super().__init__(message, report=report)


class OutputError(TissueError):
    """Writing or reading the run directory failed."""


class LockError(TissueError):
    """Another process writes the run directory (a live lock). The message names the holder;
    `break_lock=True` takes over a lock left by another host."""
