import sys

from .console import main

if __name__ == "__main__":  # guarded: Dask's spawned workers re-import __main__
    sys.exit(main())
