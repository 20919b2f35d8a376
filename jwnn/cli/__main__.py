"""``python -m jwnn.cli ...``: the ``jwnn`` command."""
import sys

from jwnn.cli import main

sys.exit(main())
