import sys

from ilc_mj.cli import main

sys.exit(main())
