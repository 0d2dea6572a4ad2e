"""The error type for bad input, shared by both packages and their CLIs."""


class InputError(ValueError):
    """Bad user input: a file, option or parameter that is wrong, with how to fix it.

    The message is one sentence that names the culprit (file, key, line or
    parameter), says what was wrong and how to fix it.  The CLIs print it on
    stderr and exit with status 2, without a traceback.
    """


def reason(exc):
    """A non-empty one-line reason for an exception, for "cannot be read (REASON)" messages.

    ``OSError`` gives its ``strerror``; exceptions without a message give their type name,
    so a message never shows an empty "()".
    """
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return " ".join(str(text).split())
