#!/usr/bin/env bash
# Regenerates the sample logs and their expected reports with imuprop's own commands.
#   bash sample_data/regenerate.sh [OUTDIR]     (default: this folder)
# IMUPROP may name the command to use (default: imuprop).
set -euo pipefail
out="${1:-$(dirname "$0")}"
imuprop=(${IMUPROP:-imuprop})
mkdir -p "$out/expected"

"${imuprop[@]}" simulate constant -o "$out/constant.csv" --rate 200 --duration 5 \
  --param axis=0.2,-0.4,1 --param rate_rad_s=1.5
"${imuprop[@]}" simulate coning -o "$out/coning.csv" --rate 200 --duration 5
"${imuprop[@]}" simulate euler-sine -o "$out/euler_sine.csv" --rate 200 --duration 10
# Pitch sweeps through 90° at 60 °/s, halfway between two samples: the Euler-rate ODE's 1/cos(pitch)
# makes that run depart from the truth by degrees, while the quaternion run stays exact.
"${imuprop[@]}" simulate gimbal-pass -o "$out/gimbal_pass.csv" --rate 100 --duration 5 \
  --param pitch_rate_deg_s=60 --param cross_s=2.505
"${imuprop[@]}" simulate euler-sine -o "$out/biased_still_start.csv" --rate 200 --duration 12 \
  --param still_s=2 --param bias_rad_s=0.004,-0.011,0.0075 --param noise_rad_s=0.002 --param seed=7
# The coning log again in the two robot containers, for the bag and MCAP quick start
# (the bag writer never overwrites, so the old files go first).
rm -f "$out/coning.bag" "$out/coning.mcap"
"${imuprop[@]}" simulate coning -o "$out/coning.bag" --rate 200 --duration 5
"${imuprop[@]}" simulate coning -o "$out/coning.mcap" --rate 200 --duration 5

for log in constant coning euler_sine gimbal_pass biased_still_start; do
  "${imuprop[@]}" integrate "$out/$log.csv" --report "$out/expected/$log.json" >/dev/null
done
