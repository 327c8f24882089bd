"""``python -m metriplectic.cli``: the same as the ``metriplectic`` command."""

import sys

from . import main

sys.exit(main())
