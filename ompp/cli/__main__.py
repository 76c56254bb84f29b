"""``python -m ompp.cli``: the ``ompp`` command."""

import sys

from ompp.cli import main

sys.exit(main())
