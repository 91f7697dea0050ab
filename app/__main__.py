"""``python -m ebd``: the command line."""
import sys

from ebd.cli import main

sys.exit(main())
