"""Errors of the replay (kept free of heavy imports: the CLI loads this first)."""

from __future__ import annotations

from ..errors import T2BipedError


class ReplayError(T2BipedError, ValueError):
    """A run cannot be replayed (bad record, bad option, server trouble).

    A ``ValueError`` like every t2biped error, so the command line reports
    it as one line without a traceback.
    """


class PortInUseError(ReplayError):
    """The requested web port is taken by another process."""
