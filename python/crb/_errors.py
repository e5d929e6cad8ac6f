"""The exceptions crb raises, defined in Python so that each can also be the built-in exception
callers already catch (``ValueError`` for bad input); ``crb._crb`` raises them by name."""


class CrbError(Exception):
    """Base of every error specific to crb. A frame index out of range raises ``IndexError``
    and a file that cannot be read an ``OSError`` instead, as Python's own containers and files
    do."""


class InputError(CrbError, ValueError):
    """The arrays or options given to ``encode`` are unusable: wrong shape or dtype, NaN or
    infinite coordinates, a face index out of range, both or neither of ``eps`` and
    ``eps_rel``, an unknown profile."""


class EpsilonTooSmallError(InputError):
    """``eps`` is below what float32 coordinates of this scene's magnitude can resolve; retry
    with at least ``min_eps``."""

    min_eps: float
    """The smallest bound the scene allows (rounded up), scene units."""

    def __init__(self, message: str, min_eps: float) -> None:
        super().__init__(message)
        self.min_eps = min_eps


class FormatError(CrbError, ValueError):
    """The data is not a valid ``.crb`` file: truncated, corrupt, hostile counts, an unknown
    version. The message says what is wrong and cites the format spec's section."""


class InternalError(CrbError, RuntimeError):
    """A bug in crb (the encoder's check of its own output failed, or it panicked). Please
    report it with the message."""
