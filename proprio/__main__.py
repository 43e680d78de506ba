"""``python -m proprio`` is the ``proprio`` command."""

import sys

from proprio.cli import main

sys.exit(main())
