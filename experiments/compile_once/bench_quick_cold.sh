#!/bin/bash
# `quavmj bench --quick` on a fresh kernel cache: TREE = a source tree (PYTHONPATH), LABEL = a name.
#   PYTHON=.venv/bin/python OUT=results experiments/compile_once/bench_quick_cold.sh TREE LABEL
# Writes OUT/LABEL.log: the bench's table, `time`'s wall and CPU seconds, the load before and after.
out=$(realpath "${OUT:-.}"); py=$(realpath "${PYTHON:-$(command -v python3)}")
d=$(mktemp -d /tmp/bq-$2-XXXX); mkdir -p "$d/cwd"; cd "$d/cwd" || exit 1
start=$(date +%s.%N); load=$(cut -d' ' -f1-3 /proc/loadavg)
( time XDG_CACHE_HOME=$d PYTHONPATH=$1 "$py" -c "import sys; from quavmj.cli import main; sys.exit(main(sys.argv[1:]))" bench --quick ) > "$out/$2.log" 2>&1
end=$(date +%s.%N); echo "label $2 wall $(echo "$end - $start" | bc) s, load before $load, after $(cut -d' ' -f1-3 /proc/loadavg)" >> "$out/$2.log"
rm -rf "$d"
