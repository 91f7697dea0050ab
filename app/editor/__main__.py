"""``python -m ebd.editor``: the editor."""
import sys

from . import main

sys.exit(main())
