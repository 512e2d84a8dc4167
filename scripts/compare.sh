#!/bin/sh
# The main job: set up, build the FMU, run the paper's comparison.
# Extra arguments go to `quadcosim compare` (e.g. --out DIR, --config FILE).
. "$(dirname "$0")/setup.sh"
exec "$VENV/bin/quadcosim" compare "$@"
