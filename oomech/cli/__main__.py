"""``python -m oomech.cli``."""
import sys

from oomech.cli import main

sys.exit(main())
