"""``python -m jaxim`` is ``python -m jaxim.study``."""

import sys

from .study import main

sys.exit(main())
