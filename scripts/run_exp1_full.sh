#!/bin/sh
# The whole of Experiment 1 at the paper's size, as in docs/results-exp1.md ("The whole of
# Experiment 1 in one run"): 24 networks of 100,000 epochs (1A: lr/lr2/lr4/lr8 x 5 seeds, 1B: a,
# 1D: ar x 3), then 1A-1D (1C on the shipped 1B network). About 70 minutes on 2 cores.
# Networks are cached in $OUT/networks (<dataset>_seed<N>_e<epochs>.tgl) and reused on a re-run.
set -e
OUT=${OUT:-results/full}
mkdir -p "$OUT"
tglean exp1 --out "$OUT" --cache "$OUT/networks" 2>&1 | tee "$OUT/exp1.log"
