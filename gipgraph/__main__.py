"""`python -m gipgraph ...` is the `gipgraph` command."""

import sys

from gipgraph.cli.main import main

sys.exit(main())
