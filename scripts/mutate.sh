#!/usr/bin/env bash
# Mutation testing of the loop's guards and counters against their fast unit tests (make mutate).
# The modules and tests are in pyproject.toml's [tool.mutmut]; of logs/logger.py only HandOver is
# run (the rest is the logger process, which these unit tests do not drive). A few minutes on 2 cores.
# Prints the counts per status and every mutant that was not killed, with its diff; the run's own
# output is kept in mutants/run.log.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin
"$BIN/pip" install -q 'mutmut==3.10.0'
rm -rf mutants
NAMES=(
  'omr_rt.control.step.*' 'omr_rt.control.shaping.*' 'omr_rt.control.estimation.*'
  'omr_rt.daemon.safety.*' 'omr_rt.realtime.clocks.*' 'omr_rt.metrics.runstats.*'
  'omr_rt.metrics.histogram.*' 'omr_rt.logs.logger.xǁHandOverǁ*'
)
mkdir -p mutants
"$BIN/mutmut" run "${NAMES[@]}" > mutants/run.log 2>&1 || { tail -40 mutants/run.log; exit 1; }
# one line per mutant: "name: status"; keep those of the names above
pattern='^ *omr_rt\.(control\.(step|shaping|estimation)|daemon\.safety|realtime\.clocks|metrics\.(runstats|histogram))\.|^ *omr_rt\.logs\.logger\.xǁHandOverǁ'
"$BIN/mutmut" results --all true | grep -E "$pattern" > mutants/results.txt
echo "mutmut: $(wc -l < mutants/results.txt) mutants"
awk '{print $NF}' mutants/results.txt | sort | uniq -c
grep -v ': killed$' mutants/results.txt | while read -r line; do
  name="${line%%:*}"
  echo
  echo "== $line"
  "$BIN/mutmut" show "$name" | grep -E '^[-+][^-+]' || true
done
