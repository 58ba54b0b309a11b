"""``python -m companion.sim``: the simulated ArduPlane process (see :mod:`.process`)."""

import sys

from companion.sim.process import main

sys.exit(main())
