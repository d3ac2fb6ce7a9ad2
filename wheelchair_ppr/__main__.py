"""``python -m wheelchair_ppr``: the same as the ``wheelchair-ppr`` command."""

import sys

from wheelchair_ppr.cli import main

sys.exit(main())
