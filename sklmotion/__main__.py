"""``python -m sklmotion``: the ``sklmotion`` command (for when the console script is not
on ``PATH``, e.g. a venv that is not activated)."""

import sys

from sklmotion.cli import main

if __name__ == "__main__":  # importing the module (e.g. to walk the package) runs nothing
    sys.exit(main())
