"""Errors a user sees as one line (the CLI prints ``str(err)`` and exits with status 2)."""


class UserError(Exception):
    """Bad input or a bad argument: the message says what and where."""


class FormatError(UserError):
    """A file that cannot be read: the message names the file and the place."""


def listing(names, most: int = 8) -> str:
    """``names`` as a comma-separated list for a message, the first ``most`` of them and how many
    more: a message about a large file stays one readable line."""
    names = [str(n) for n in names]
    if len(names) <= most:
        return ", ".join(names)
    return f"{', '.join(names[:most])} and {len(names) - most} more"
