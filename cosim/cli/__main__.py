"""``python -m cosim.cli``: the same as the ``upfc-cosim`` entry point."""
import sys

from cosim.cli import main

sys.exit(main())
