#!/usr/bin/env bash
# Time `make train` on a fresh clone, phase by phase: install (the venv), build (extension and
# aifm-server, release), training, evaluation; then the venv's size and whether Ray is in it.
# Wall-clock times mean something only on an otherwise idle machine.
#
#   tools/measure_make_train.sh [REV] [WORKDIR]     # REV: a commit of this repository (HEAD)
#
# The uv cache decides what "install" measures: by default a new empty one in WORKDIR (every
# wheel downloaded: a new user); UV_CACHE_DIR=~/.cache/uv (say) measures a warm cache. Cargo's
# registry (~/.cargo) is reused either way. Compare with the commit before issue 21 by running
# it with REV=<that commit>: its install phase is `make venv` (it has no venv-train).
set -euo pipefail
src=$(git -C "$(dirname "$0")" rev-parse --show-toplevel)
rev=${1:-HEAD}
work=${2:-$(mktemp -d /tmp/aifm-measure.XXXXXX)}
mkdir -p "$work"
git clone -q "$src" "$work/aifm"
cd "$work/aifm"
git checkout -q "$rev"
export UV_CACHE_DIR=${UV_CACHE_DIR:-$work/uv-cache}
echo "commit $(git rev-parse --short HEAD), uv cache $UV_CACHE_DIR, $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"

phase() { # phase NAME COMMAND...: run it, print its wall time
  local name=$1 t0 t1
  shift
  t0=$(date +%s.%N)
  "$@" > "$work/$name.log" 2>&1 || { echo "$name failed: $work/$name.log" >&2; tail "$work/$name.log" >&2; exit 1; }
  t1=$(date +%s.%N)
  printf '%-11s %7.1f s\n' "$name" "$(echo "$t1 - $t0" | bc)" | tee -a "$work/phases.txt"
}

if make -n venv-train > /dev/null 2>&1; then install=venv-train; else install=venv; fi
train_cmd=$(make -s print-TRAIN_CMD 2> /dev/null || true)
eval_cmd=$(make -s print-EVAL_CMD 2> /dev/null || true)
: "${train_cmd:=.venv/bin/python -m aifm train --algo ppo --env AIFM/Heading-v1 --out runs/ppo/AIFM-Heading-v1 --force}"
: "${eval_cmd:=.venv/bin/python -m aifm evaluate runs/ppo/AIFM-Heading-v1 --compare pid --episodes 100}"

phase install make "$install"
phase build make develop
phase training bash -c "$train_cmd"
phase evaluation bash -c "$eval_cmd"
echo "venv: $(du -sh .venv | cut -f1) ($(du -sh --apparent-size .venv | cut -f1) apparent; hard links into the uv cache)"
if .venv/bin/python -m pip show ray > /dev/null 2>&1; then echo "ray: installed"; else echo "ray: not installed (pip show ray fails)"; fi
grep -h "success" "$work/evaluation.log" | head -3
echo "logs and phases.txt in $work"
