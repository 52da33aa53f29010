#!/bin/sh
# Full-size Experiment 1 runs as used for docs/results-exp1.md (outputs in results/full/).
# Networks are cached in results/full/networks (<dataset>_seed<N>_e<epochs>.tgl) and reused.
set -e
OUT=${OUT:-results/full}
mkdir -p "$OUT"
# 1B: train on a, continue to 40k epochs, then the protocol with that network
tglean exp1b --out "$OUT/exp1b_e10000" --cache "$OUT/networks" 2>&1 | tee "$OUT/exp1b_e10000.log"
python scripts/continue_training.py "$OUT/networks/a_seed0_e10000.tgl" a 10000 40000 | tee "$OUT/continue_a.log"
tglean exp1b --out "$OUT/exp1b" --network "$OUT/networks/a_seed0_e40000.tgl" 2>&1 | tee "$OUT/exp1b.log"
# 1C with the 1B network
tglean exp1c --out "$OUT/exp1c" --network "$OUT/networks/a_seed0_e40000.tgl" 2>&1 | tee "$OUT/exp1c.log"
# 1D: 3 networks on ar, 400 samples per goal and condition
tglean exp1d --out "$OUT/exp1d" --cache "$OUT/networks" --samples 400 2>&1 | tee "$OUT/exp1d.log"
# 1A: 4 datasets x 5 seeds x 10 goals, 5000 epochs
tglean exp1a --out "$OUT/exp1a" --cache "$OUT/networks" --epochs 5000 2>&1 | tee "$OUT/exp1a.log"
