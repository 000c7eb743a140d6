#!/bin/bash
# The run directories under docs/results/mujoco are kept packed (tools/tidy_runs.py); rebuild them
# first to run this there: python3 tools/tidy_runs.py unpack docs/results/mujoco docs/results/mujoco
# Every new evaluation of the two resumed Walker2d runs: re-evaluate its last checkpoint with the
# carried state (must match progress.csv) and with --stateless. Run beside the two
# training processes; smode-s6b is `cargo build` of commit c143abf (the first with --stateless).
: "${REPO:?set REPO to the repository root}"
B=$REPO/runs/bin/smode-s6b
W=$REPO/runs/s6watch
OUT=$W/stateless.csv
[ -f $OUT ] || echo "seed,step,progress_eval_tar,carried_tar,carried_fluct,stateless_tar,stateless_fluct" > $OUT
declare -A seen
for s in 0 1; do seen[$s]=$(awk -F, -v s=$s '$1==s{x=$2} END{print x}' $OUT); done
while true; do
  for s in 0 1; do
    R=$REPO/runs/walker2d-smode-espu1-s$s
    row=$(tail -1 $R/progress.csv); step=${row%%,*}
    if [ "${seen[$s]}" != "$step" ]; then
      seen[$s]=$step
      d=$W/s$s; rm -rf $d; mkdir -p $d/checkpoints
      cp $R/config.yaml $d/; cp $R/checkpoints/last.safetensors $d/checkpoints/
      ptar=$(echo "$row" | cut -d, -f16)
      c=$(nice -n 15 $B eval --run $d --episodes 10 --quiet | sed 's/.*TAR \([^ ]*\) ± [^ ]*  fluctuation \([^ ]*\) .*/\1,\2/')
      n=$(nice -n 15 $B eval --run $d --episodes 10 --quiet --stateless | sed 's/.*TAR \([^ ]*\) ± [^ ]*  fluctuation \([^ ]*\) .*/\1,\2/')
      echo "$s,$step,$ptar,$c,$n" >> $OUT
      mkdir -p $W/keep/s$s-$step; cp -r $d/eval $W/keep/s$s-$step/
    fi
  done
  sleep 20
done
