#!/bin/bash
# Table 3 on InvertedDoublePendulum-v5: MLP and SmODE, DSAC-T, both noise levels, 2 seeds, 60k steps
: "${EXP:?set EXP to the directory the runs were made in}"
cd $EXP/t3idp
$EXP/bin/smode-df44812 ablate --what table3 \
  --variants inverted-double-pendulum-mlp,inverted-double-pendulum-smode \
  --levels level1,level2 --seeds 2 --steps 60000 --jobs 2 --out $EXP/t3idp/runs
