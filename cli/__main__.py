"""`python -m granval.cli`: the same as the `granval` command."""
import sys

from granval.cli import main

sys.exit(main())
