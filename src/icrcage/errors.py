"""Errors that are the user's to fix: the CLI prints them as one line, without a traceback."""


class UserError(Exception):
    """A bad input or an impossible configuration value.

    The message names the input and the reason, e.g. ``"banana.stl: file is empty"``. The CLI
    prints it as ``error: <message>`` and exits with status 2.
    """
