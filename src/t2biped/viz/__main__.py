"""``python -m t2biped.viz RUN_FILE ...``: the replay command on its own."""

import sys

from .cli import main

sys.exit(main())
