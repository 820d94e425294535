"""``python -m cgda``: the ``cgda`` command, without the working folder on the import path.

``python -m`` puts the working folder first on the import path, so that a ``numba.py`` lying there would be
imported in numba's place. ``python -m cgda`` takes it off again before anything is imported but this package's
``__init__`` (which imports nothing). ``python -m cgda.cli`` cannot: Python runs ``cgda.cli``'s own imports
before any line of it could mend the path, so it imports from the working folder as any ``python -m`` does;
run ``cgda``, ``python -m cgda`` or ``python -P -m cgda.cli``.
"""

import os
import sys

if not sys.flags.safe_path and sys.path and sys.path[0] in ("", os.getcwd()):
    del sys.path[0]

from cgda.cli import main  # noqa: E402 - only once the path is mended

sys.exit(main())
