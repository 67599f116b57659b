"""Compares two runs of tools/scene-compare/run.sh: a few headline metrics side by side, and
every field of evaluation.json but the timings (DIFF when any differs).

usage: python3 tools/scene-compare/compare.py OUT/TAG_A OUT/TAG_B
"""
import json, sys, os
A, B = sys.argv[1], sys.argv[2]
keys = [('segmentation','misclassification'),('segmentation','parts_found'),('chain','joints_found'),('chain','tree_correct'),
        ('reconstruction','e3d'),('joints','axis_error_deg'),('joints','location_error'),('joints','angle_range_error_deg'),('workspace','pgc'),('timing_s','merge')]
def get(d, k):
    try: return d[k[0]][k[1]]
    except Exception: return None
names = [l.split()[0] for l in open(os.path.join(os.path.dirname(os.path.abspath(__file__)), 'scenes.txt')) if l.strip()]
print(f"{'scene':8} " + " ".join(f"{k[1][:10]:>21}" for k in keys))
for n in names:
    pa, pb = f'{A}/{n}/evaluation.json', f'{B}/{n}/evaluation.json'
    if not (os.path.exists(pa) and os.path.exists(pb)):
        print(n, 'missing'); continue
    a, b = json.load(open(pa)), json.load(open(pb))
    row = []
    same = True
    for k in keys:
        x, y = get(a,k), get(b,k)
        if k[0] != 'timing_s' and x != y: same = False
        fmt = lambda v: ('%.4g' % v) if isinstance(v, float) else str(v)
        row.append(f"{fmt(x):>10}/{fmt(y):<10}")
    def flat(d, p=''):
        out = {}
        for k, v in d.items():
            if isinstance(v, dict):
                out.update(flat(v, p + k + '.'))
            else:
                out[p + k] = v
        return out
    fa, fb = flat(a), flat(b)
    fields = [k for k in sorted(set(fa) | set(fb)) if not k.startswith('timing') and fa.get(k) != fb.get(k)]
    print(f"{n:8} " + " ".join(row) + ("" if same and not fields else "  DIFF " + ",".join(fields[:6])))
