"""`python -m screenflow ...` = the `screenflow` command."""
import sys

from screenflow.cli import main

sys.exit(main())
