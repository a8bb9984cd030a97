#!/bin/bash
# bench --quick on a fresh cache: $1 = tree (PYTHONPATH), $2 = label
d=$(mktemp -d /tmp/i37-bq-$2-XXXX); mkdir -p $d/cwd; cd $d/cwd
start=$(date +%s.%N); load=$(cut -d' ' -f1-3 /proc/loadavg)
( time XDG_CACHE_HOME=$d PYTHONPATH=$1 /work/wt/i37/.venv/bin/python -c "import sys; from quavmj.cli import main; sys.exit(main(sys.argv[1:]))" bench --quick ) > /work/wt/i37-ref/bq/$2.log 2>&1
end=$(date +%s.%N); echo "label $2 wall $(echo "$end - $start" | bc) s, load before $load, after $(cut -d' ' -f1-3 /proc/loadavg)" >> /work/wt/i37-ref/bq/$2.log
rm -rf $d
