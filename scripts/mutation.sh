#!/bin/sh
# Mutation testing with mutmut: the mutants of the control laws (controllers/),
# the configuration (cosim/config.py) and the master (cosim/master.py), each run
# against the tests that reach the mutated function ([tool.mutmut] in
# pyproject.toml). Prints every mutant that survived and the score
# (killed + timed out) / (all mutants - skipped). Resumable: a second run retests
# only what changed. Extra arguments go to `mutmut run` (e.g. a mutant name
# pattern such as 'cosim.config*'). `.venv/bin/mutmut show NAME` prints a
# mutant's diff. Not in CI: more than an hour on 2 cores (docs/testing.md).
. "$(dirname "$0")/setup.sh"
cd "$ROOT"
"$VENV/bin/mutmut" run --max-children "${MUTATION_JOBS:-2}" "$@" >/dev/null
"$VENV/bin/mutmut" export-cicd-stats >/dev/null
echo "surviving mutants:"
"$VENV/bin/mutmut" results
"$VENV/bin/python" - <<'PY'
import json
s = json.load(open("mutants/mutmut-cicd-stats.json"))
caught = s["killed"] + s["timeout"]
checked = caught + s["survived"] + s["no_tests"] + s["suspicious"] + s["segfault"]
left = s["total"] - s["skipped"] - checked
print(f"mutation score: {caught} of {checked} mutants killed = {100 * caught / checked:.1f} % "
      f"(survived {s['survived']}, no test {s['no_tests']}, suspicious {s['suspicious']}"
      + (f"; {left} not run yet: run the script again to go on)" if left else ")"))
PY
