#!/bin/bash
# replay stored sets with snapshot $1 into out/s40/$2_<set>
snap=$1; tag=$2
cd /work/main
for pair in "s37/blind_2094 2094" "s36/arb_2091 2091" "s36/arb_2092 2092" "s37/blind_2095 2095"; do
  set -- $pair; src=$1; seed=$2
  dst=out/s40/${tag}_$seed
  [ -f $dst/scores.json ] && continue
  mkdir -p $dst && cp -r out/$src/{cases,packings,specs.json} $dst/
  PYTHONPATH=$snap .venv/bin/python $snap/studies/blind_check.py --cases 24 --seed $seed --replicates 5 --workers 2 --library runs/gap_library/library_quick_level.joblib --directed decide --out $dst > $dst.log 2>&1
done
