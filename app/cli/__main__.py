"""``python -m ebd.cli``: the command line."""
import sys

from ebd.cli import main

sys.exit(main())
