#!/bin/bash
cd /work/main
snap=/tmp/snap40b
for pair in "s36/arb_2092 2092" "s37/blind_2094 2094" "s36/arb_2091 2091"; do
  set -- $pair; src=$1; seed=$2
  dst=out/s40/postb_$seed
  [ -f $dst/scores.json ] && continue
  mkdir -p $dst && cp -r out/$src/{cases,packings,specs.json} $dst/
  PYTHONPATH=$snap .venv/bin/python $snap/studies/blind_check.py --cases 24 --seed $seed --replicates 5 --workers 1 --library runs/gap_library/library_quick_level.joblib --directed decide --out $dst > $dst.log 2>&1
done
