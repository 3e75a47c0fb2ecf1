#!/usr/bin/env bash
# Re-locks the dependencies to today's releases and runs the whole suite: the upgrade path.
#
#     bash tools/relock.sh            # re-lock, install the new lock into .venv, run the suite
#     bash tools/relock.sh --no-test  # re-lock and install only
#
# pyproject.toml keeps the compatible ranges (an upper bound on every major); the two lock files
# pin what setup.sh installs, exactly:
#   requirements-test.lock  the project's dependencies and the `test` extra (bash setup.sh --test)
#   requirements.lock       the project's dependencies alone (bash setup.sh), constrained by the
#                           test lock so both name the same version of every shared package
# Both are written by `uv pip compile --universal` (one resolution for every platform and Python
# >= 3.11; where a package has no release for every Python the lock pins one per Python line,
# under an environment marker). Commit the locks only when the suite passed; `git diff *.lock`
# shows what moved. Needs .venv (bash setup.sh --test) and network access to PyPI.
set -euo pipefail
cd "$(dirname "$0")/.."
run_tests=1
[ "${1:-}" = "--no-test" ] && run_tests=0
[ -x .venv/bin/python ] || { echo "relock: no .venv; run bash setup.sh --test first" >&2; exit 2; }
[ -x .venv/bin/uv ] || .venv/bin/python -m pip install -q 'uv>=0.5,<1'

compile() {
  .venv/bin/uv pip compile pyproject.toml --universal --python-version 3.11 --upgrade --quiet \
    --custom-compile-command "bash tools/relock.sh" "$@"
}
compile --extra test -o requirements-test.lock
compile -c requirements-test.lock -o requirements.lock
echo "relock: wrote requirements-test.lock and requirements.lock"

.venv/bin/python -m pip install -q -r requirements-test.lock
.venv/bin/python -m pip install -q --no-deps -e .
if [ "$run_tests" = 1 ]; then
  .venv/bin/python -m pytest -n 2 -q -p no:cacheprovider
  echo "relock: the suite passed on the new lock; review git diff requirements*.lock and commit"
fi
