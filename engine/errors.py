"""Errors a user sees as one line (the CLI prints ``str(err)`` and exits with status 2)."""


class UserError(Exception):
    """Bad input or a bad argument: the message says what and where."""


class FormatError(UserError):
    """A file that cannot be read: the message names the file and the place."""
