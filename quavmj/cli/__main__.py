"""``python -m quavmj.cli``: the ``quavmj`` command."""

import sys

from quavmj.cli.entry import main

sys.exit(main())
