"""torsim's own exceptions: bad user input, and a run that failed for physical reasons.

The CLI turns :class:`TorsimInputError` into one line on stderr and exit code 2, and
:class:`SimulationFailed` into one line and exit code 1, never a traceback. A campaign stores a
case that raised either as ``failed`` with the message as its reason (no traceback: the message
says it all) and goes on. :class:`ResourceExhausted` (a full disk, a lost database server,
workers that keep dying) is one line and exit code 1: not the user's input, and nothing
half-written is left behind.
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


class SimulationFailed(RuntimeError):
    """A run that failed for a physical reason: the solver gave up, the state became
    non-finite, or a wheel ran away (the message names the wheel, the time [s] and its slip
    velocity [m/s]). The CLI prints it in one line with exit code 1; a campaign stores the
    case as ``failed`` with the message."""


class ResourceExhausted(RuntimeError):
    """Something the run needs ran out or went away: the disk is full, the database server is
    gone, every worker process keeps dying. The message says what could not be done, where,
    and what is stored; running the command again once the resource is back completes it."""


# The error texts of cases stored as failed for a reason outside the case — a worker process
# that died (the out-of-memory killer, a kill from outside), the memory cap of --worker-memory —
# begin with one of these. A rerun of the campaign runs such cases again; a case that failed by
# itself (diverged, ran away, bad input) stays failed unless asked (``--retry-failed``).
OUTSIDE_FAILURES = ("WorkerDied:", "MemoryError:")


def failed_outside(error: str | None) -> bool:
    """Whether a stored failed case's ``error`` names a reason outside the case
    (``OUTSIDE_FAILURES``)."""
    return (error or "").startswith(OUTSIDE_FAILURES)
