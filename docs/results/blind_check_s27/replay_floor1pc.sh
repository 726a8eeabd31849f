#!/bin/bash
# replay the compliance labs of sets 2064-2067 under library v6 (ductility floor)
cd /work/main
for S in 2064 2065 2066 2067; do
  src=out/blind_s26_${S}_k5; dst=out/s27/replay10_${S}
  if [ ! -d $dst ]; then
    mkdir -p $dst && cp -r $src/cases $src/packings $src/specs.json $src/diagnoses $dst/
    for c in $(python3 -c "import json; print(' '.join(x['name'] for x in json.load(open('$src/specs.json')) if x['effect']=='compliance'))"); do
      rm -rf $dst/diagnoses/${c}_full $dst/diagnoses/${c}_removed
    done
  fi
  draw=rotate; [ $S = 2067 ] && draw=random
  PYTHONPATH=/tmp/snap27 .venv/bin/python /tmp/snap27/studies/blind_check.py --cases 24 --seed $S --replicates 5 --packing-pool 40 --workers 2 --library runs/gap_library/library_quick.joblib --pool-draw $draw --out $dst > $dst.json 2> $dst.err
  echo "$S done $(date)"
done
