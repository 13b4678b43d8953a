#!/usr/bin/env bash
# Demonstrator and random-policy goal rates, 2000 episodes each, noise on (issue 3 / README table).
set -euo pipefail
out=experiments/results/calibration
mkdir -p "$out"
for s in 1v1 2v2 2v5 4v5; do
  dcdac eval --policy scripted --scenario "$s" --episodes 2000 --json "$out/scripted-$s.json"
  dcdac eval --policy random --scenario "$s" --episodes 2000 --json "$out/random-$s.json"
done
