#!/usr/bin/env bash
# Training step (SUMO and, where the shared files exist, ApolloScape) and 8- vs 48-agent forward
# (synthetic) of several git revisions, measured by this tree's benchmark scripts against each
# revision's package, interleaved over REPS repetitions in one run so that every figure shares
# the machine's state:
#   benchmarks/compare_revisions.sh fbc77c3 HEAD     (or: make bench-compare REVS="fbc77c3 HEAD")
# Each revision is checked out into a temporary git worktree, removed at the end. The last lines
# summarise the log (benchmarks/compare_summary.py): each revision's median over the repetitions
# and the per-repetition speed-ups with their median.
set -euo pipefail
root=$(git rev-parse --show-toplevel)
python=${PYTHON:-$root/.venv/bin/python}
reps=${REPS:-3}
tmp=$(mktemp -d)
revs=("$@")
cleanup() {
  for rev in "${revs[@]}"; do git -C "$root" worktree remove --force "$tmp/$rev" 2>/dev/null || true; done
  rm -rf "$tmp"
}
trap cleanup EXIT
mkdir "$tmp/suite" && cp -r "$root/benchmarks" "$tmp/suite/"
for rev in "${revs[@]}"; do git -C "$root" worktree add --quiet --detach "$tmp/$rev" "$rev"; done
{
  for rep in $(seq "$reps"); do
    for rev in "${revs[@]}"; do
      echo "== $rev ($(git -C "$tmp/$rev" rev-parse --short HEAD)), repetition $rep"
      cd "$tmp/suite"
      PYTHONPATH="$tmp/$rev:$tmp/suite" "$python" -m benchmarks.bench_train \
        --apollo "$root/../shared/data/apolloscape/prediction_train" 2>/dev/null | grep -E "^(SUMO|ApolloScape)"
      PYTHONPATH="$tmp/$rev:$tmp/suite" "$python" -m benchmarks.bench_agents --agents 8 48 \
        --synthetic-only 2>/dev/null | grep "N ="
    done
  done
} | tee "$tmp/log"
cd "$tmp/suite" && "$python" -m benchmarks.compare_summary < "$tmp/log"
