"""`python -m pzc ARGS`: the `pzc` command."""
import sys

from pzc.cli import main

sys.exit(main())
