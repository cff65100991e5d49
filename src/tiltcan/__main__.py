import sys

from tiltcan.cli import main

sys.exit(main())
