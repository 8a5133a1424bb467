"""Exceptions shared by the whole workbench, with the exit codes the CLI maps them to."""


class OomechError(Exception):
    """Base class of all oomech errors."""

    exit_code = 1


class InputError(OomechError, ValueError):
    """Bad user input: names the field and its allowed range. CLI exit code 2."""

    exit_code = 2

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class SolverError(OomechError, RuntimeError):
    """A solver did not converge. CLI exit code 3."""

    exit_code = 3
