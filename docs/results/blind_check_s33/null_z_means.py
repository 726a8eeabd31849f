"""The directed test's z's on a blind set's effect-free labs: each candidate's mean over the
set's "no gap" full diagnoses that ran it, and pooled with its sd (a centred null: ~0, sd ~1.06).
Run: python docs/results/blind_check_s33/null_z_means.py OUT/blind_SET ... (output:
null_z_means.txt beside it, sets 2085-2088)."""
import json, glob, sys, numpy as np
allz = {}
for sd in sys.argv[1:]:
    sp = json.load(open(f'{sd}/specs.json'))
    specs = {s['name']: s for s in (sp['cases'] if isinstance(sp, dict) else sp)}
    zs = {}
    for f in glob.glob(f'{sd}/diagnoses/*_full/diagnosis.json'):
        r = json.load(open(f)); name = f.split('/')[-2][:-5]
        if specs[name]['effect'] != 'none' or not r.get('dem_directed'): continue
        for c, z in r['dem_directed']['z'].items(): zs.setdefault(c, []).append(z); allz.setdefault(c, []).append(z)
    print(sd.split('/')[-1], {c: (round(float(np.mean(v)),2), len(v)) for c, v in zs.items()})
print('pooled', {c: (round(float(np.mean(v)),2), round(float(np.std(v, ddof=1)),2), len(v)) for c, v in allz.items()})
