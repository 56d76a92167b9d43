"""``python -m activeslam`` runs the ``activeslam`` command."""

import sys

from .cli import main

sys.exit(main())
