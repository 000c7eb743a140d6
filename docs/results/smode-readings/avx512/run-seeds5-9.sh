#!/bin/bash
# The run directories under docs/results/smode-readings are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/smode-readings docs/results/smode-readings
# Seeds 5-9 of the targets' comparison (smoothing grid's mlp and smode arms, Gaussian 0.2) on the AVX-512 path.
: "${EXP:?set EXP to the directory the runs were made in}"
: "${REPO:?set REPO to the repository root}"
cd $EXP/veh-ofilter
B=$EXP/bin/smode-d91e71a
echo "grid10 start $(date -u +%T)" >> times.log
$B --quiet --out out ablate --env vehicle-dlc --what smoothing --variants mlp,smode --levels 0.2 --seeds 10 --jobs 2 > grid10.log 2>&1
echo "grid10 end $(date -u +%T) rc $?" >> times.log
mkdir -p links10 slinks10
for s in 5 6 7 8 9; do
  for v in mlp smode; do
    d=out/ablation-vehicle-dlc-smoothing/runs/$v-noise0.2-s$s
    $B --quiet eval --run "$d" --episodes 20 > /dev/null 2>&1
  done
  d=out/ablation-vehicle-dlc-smoothing/runs/smode-noise0.2-s$s
  $B --quiet eval --run "$d" --episodes 20 --stateless > /dev/null 2>&1
  ln -sfn "$(readlink -f out/ablation-vehicle-dlc-smoothing/runs/mlp-noise0.2-s$s)" links10/mlp-noise0.2-s$s
  ln -sfn "$(readlink -f $d)" slinks10/smode-noise0.2-s$s
done
echo "diag10 end $(date -u +%T)" >> times.log
bash $REPO/docs/results/smode-readings/closed/closed.sh $B links10 closed10-0.2.csv traces10 0.2 gaussian 2> closed10.err
bash $REPO/docs/results/smode-readings/closed/closed.sh $B slinks10 closed10-smode-0.2.csv traces10 0.2 gaussian 2> closed10-smode.err
echo "closed10 end $(date -u +%T)" >> times.log
