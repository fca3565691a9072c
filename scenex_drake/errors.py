"""The one exception type the command line turns into a one-line error."""


class ScenexError(Exception):
    """Bad user input (a file, a field, a value) or an unrecoverable run condition.

    The message must name the bad field or file and say what was expected; the
    ``scenex`` command prints it on one line and exits with status 2.
    """
