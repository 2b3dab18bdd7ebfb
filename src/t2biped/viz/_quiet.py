"""Import meshcat once with its import-time DeprecationWarning silenced.

meshcat 0.3.2's server module imports ``zmq.eventloop.ioloop``, which
pyzmq >= 17 deprecates; the warning says nothing a replay user can act on.
Every module of this package that uses meshcat imports this one first.
"""

import warnings

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=r"zmq\.eventloop\.ioloop is deprecated",
                            category=DeprecationWarning)
    import meshcat  # noqa: F401
    import meshcat.servers.zmqserver  # noqa: F401
