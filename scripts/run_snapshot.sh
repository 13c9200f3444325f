#!/usr/bin/env bash
# Run `reefscout` from the sources of one commit, at low priority, for runs of hours.
#
#   scripts/run_snapshot.sh COMMIT [reefscout arguments...]
#   scripts/run_snapshot.sh c8a4cce mission reproduce tables --missions 1500 -o results/full
#
# The sources of COMMIT are unpacked into a folder of their own (kept in
# ${REEFSCOUT_SNAPSHOTS:-/tmp/reefscout-snapshots}/COMMIT), so the working tree can change while
# the run goes on.  A resumable run (`mission reproduce tables`, `fuse reproduce`) only accepts
# its checkpoint from the code that wrote it: resume it with the same COMMIT.
set -euo pipefail
if [ $# -lt 1 ]; then
  echo "usage: $0 COMMIT [reefscout arguments...]" >&2
  exit 2
fi
top=$(git -C "$(dirname "$0")" rev-parse --show-toplevel)
commit=$(git -C "$top" rev-parse --verify --quiet "$1^{commit}") || {
  echo "error: $1 is not a commit of $top" >&2
  exit 2
}
shift
dest=${REEFSCOUT_SNAPSHOTS:-/tmp/reefscout-snapshots}/$commit
if [ ! -f "$dest/src/reefscout/__init__.py" ]; then
  mkdir -p "$dest.tmp"
  git -C "$top" archive "$commit" src | tar -x -C "$dest.tmp"
  mv "$dest.tmp" "$dest"
fi
python=${PYTHON:-$top/.venv/bin/python}
cd "$top"
# the snapshot lies outside the checkout, so point it at the shared data the checkout would use
if [ -z "${REEFSCOUT_DATA:-}" ] && [ -d "$top/../shared/data" ]; then
  export REEFSCOUT_DATA="$top/../shared/data"
fi
PYTHONPATH="$dest/src" exec nice -n "${NICE:-19}" "$python" -m reefscout "$@"
