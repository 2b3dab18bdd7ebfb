"""Exception classes of t2biped, all under :class:`T2BipedError`.

Bad input (a parameter, a shape, a path, a file) derives from ``ValueError``
too, so that callers who only know the standard library still catch it; a
run that leaves the model's validity is a :class:`SimulationError`
(``RuntimeError``), and a filter step that produces NaN from finite input is
a :class:`t2biped.estimation.base.NumericalError`.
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


class ReachError(ParameterError):
    """A plan needs a pose out of the legs' reach (a trunk lean whose CoM correction moves the hip too far).
    For a user's preset it is a bad parameter; for a tuner's candidate, an infeasible point (scored as a fall)."""
