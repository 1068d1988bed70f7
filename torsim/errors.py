"""The one exception type for bad user input.

The CLI turns it into one line on stderr and exit code 2, never a traceback.
"""


class TorsimInputError(ValueError):
    """Bad input: names where it came from, which key, and what was expected.

    Parameters
    ----------
    message:
        What is wrong and what was expected.
    source:
        The file (or ``--set``, or ``scenario``) the value came from.
    key:
        Dotted path of the offending key, if there is one.
    """

    def __init__(self, message: str, source: str | None = None, key: str | None = None):
        self.source = source
        self.key = key
        self.detail = message
        parts = [p for p in (source, key) if p]
        prefix = ": ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)
