"""`python -m canav ...` runs the `canav` command (canav.cli)."""

import sys

from canav.cli import main

sys.exit(main())
