"""``python -m jwnn ...``: the ``jwnn`` command."""
import sys

from jwnn.cli import main

sys.exit(main())
