"""``python -m jaxim.study``."""

import sys

from . import main

sys.exit(main())
