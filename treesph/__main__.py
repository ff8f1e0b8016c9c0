import sys

from treesph.cli import main

sys.exit(main())
