"""The one exception type for mistakes a user can fix (bad flag, missing file, corrupt input).

The CLI turns it into a single ``hoilgen: error: ...`` line and exit status 2; library callers
can catch it like any other exception. Programming errors keep their normal tracebacks.
"""


class UserError(Exception):
    """A problem with the user's input, reported as one line without a traceback."""
