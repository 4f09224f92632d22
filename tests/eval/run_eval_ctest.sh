#!/bin/sh
# The ctest `eval` (tests/eval/CMakeLists.txt): reacq-eval with --method reacq at --stride 1,10 on
# the four oxford_* sequences and the first 300 frames of tld_car, checked against the thresholds
# file. Exits 77 (ctest SKIP_RETURN_CODE) when the shared data is absent.
# usage: run_eval_ctest.sh REACQ_EVAL DATA_DIR OUT_DIR THRESHOLDS_JSON
set -u
if [ $# -ne 4 ]; then
  echo "usage: $0 REACQ_EVAL DATA_DIR OUT_DIR THRESHOLDS_JSON" >&2
  exit 1
fi
eval_bin=$1
seqs=$2/sequences
out=$3
thresholds=$4
for s in oxford_graf oxford_boat oxford_bikes oxford_leuven tld_car otb_car4; do
  if [ ! -f "$seqs/$s/teach.txt" ]; then
    echo "SKIPPED: the shared real data is absent ($seqs/$s not found); configure with"
    echo "-DREACQ_DATA_DIR=/path/to/shared/data to run the evaluation test"
    exit 77
  fi
done
rm -rf "$out"
exec "$eval_bin" --method reacq --stride 1,10 --revisit --max-frames 300 --jobs 2 --no-progress \
  --strip 4 --out "$out" --check "$thresholds" \
  "$seqs/oxford_graf" "$seqs/oxford_boat" "$seqs/oxford_bikes" "$seqs/oxford_leuven" \
  "$seqs/tld_car" "$seqs/otb_car4"
