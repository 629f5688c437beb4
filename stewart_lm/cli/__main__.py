"""``python -m stewart_lm.cli``: the ``stewart-lm`` command."""

import sys

from . import main

sys.exit(main())
