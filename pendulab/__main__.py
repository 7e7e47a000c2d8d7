"""``python -m pendulab``: the same command line as ``pendulab``."""
import sys

from pendulab.cli import main

sys.exit(main())
