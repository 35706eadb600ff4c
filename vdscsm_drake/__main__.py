"""``python -m vdscsm_drake`` runs the vdscsm command line."""

import sys

from vdscsm_drake.cli import main

sys.exit(main())
