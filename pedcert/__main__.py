"""``python -m pedcert``: the same command line as the ``pedcert`` console script."""

import sys

from pedcert.cli import main

sys.exit(main())
