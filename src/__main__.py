"""``python -m windowcount TASK ...``: the same as the ``windowcount`` command."""
import sys

from windowcount.cli.main import main

sys.exit(main())
