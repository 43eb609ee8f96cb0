"""Errors of the application shell that map to exit codes."""


class ConfigError(Exception):
    """Bad usage or configuration: one line, exit code 2."""


class RunAborted(Exception):
    """The operator (or a signal) aborted the run."""


class RunFailed(Exception):
    """The experiment could not go on (interlock, instrument, protocol check)."""
