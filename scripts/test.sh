#!/bin/sh
# The whole test suite: set up, build the FMU, run pytest.
# Extra arguments go to pytest (e.g. -x, -k fuzzy).
. "$(dirname "$0")/setup.sh"
cd "$ROOT"
exec "$VENV/bin/python" -m pytest "$@"
