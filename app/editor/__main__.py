"""``python -m ebd.editor``: the editor."""
import sys

from ebd.editor import main

sys.exit(main())
