"""The package's exceptions.

Every error ``ibps`` raises on bad input is a subclass of :class:`Error` and of the built-in
exception it always was (``ValueError``), so ``except ValueError`` keeps working; a missing or
unreadable file is the built-in ``OSError`` subclass (``FileNotFoundError``, ...), with
``filename`` set; a wrong argument type is ``TypeError``; Ctrl-C is ``KeyboardInterrupt``.
"""


class Error(Exception):
    """Base class of the exceptions defined by ibps."""


class InvalidInputError(Error, ValueError):
    """An invalid model, document, array or argument; the message names the place (a state,
    action or index) and the offending value, NaN and infinity included."""


class SettingsError(Error, ValueError):
    """A learner or session setting out of its range (``invalid setting `NAME`: ...``)."""


class InconsistentError(Error, ValueError):
    """No utility on the unit sphere explains the judgments under the agent's noise model."""


class OutOfTurnError(Error, ValueError):
    """A call out of turn: a verdict on the first demonstration, none on a later one, an undo
    with nothing to undo."""


class InternalError(Error, ValueError):
    """A failure inside the native engine that is not the caller's doing (a bug: please report
    it with the message); the object it happened on is left as it was."""


__all__ = [
    "Error",
    "InconsistentError",
    "InternalError",
    "InvalidInputError",
    "OutOfTurnError",
    "SettingsError",
]
