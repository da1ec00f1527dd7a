import sys

from lexlcm.cli import main

sys.exit(main())
