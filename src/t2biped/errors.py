"""Exception classes of t2biped.

Every class derives from ``ValueError`` so that callers who only know the
standard library still catch bad input, while callers who care can tell
the cases apart.
"""


class T2BipedError(Exception):
    """Base class of every error raised by t2biped."""


class ParameterError(T2BipedError, ValueError):
    """A physical or design parameter is invalid (names the field)."""


class URDFError(T2BipedError, ValueError):
    """A URDF file or string cannot be parsed or loaded."""


class ShapeError(T2BipedError, ValueError):
    """An array argument has the wrong shape."""


class PathError(T2BipedError, ValueError):
    """A path given to read or write is unusable: empty, missing, a directory,
    or not a regular file (a FIFO, a device, a socket). Names the path."""


class SimulationError(T2BipedError, RuntimeError):
    """A simulated run left the model's validity (fall, lift-off, divergence)."""
