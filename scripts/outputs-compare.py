#!/usr/bin/env python3
"""outputs-compare.py BEFORE AFTER (two directories of scripts/outputs-run.sh): every file under BEFORE must exist under AFTER with the same bytes,
except JSON fields that hold wall times, checksums or provenance (compared after dropping them),
and log.txt (compared with timings masked). Prints one line per difference; exit 1 if any."""
import json, os, re, sys
A, B = sys.argv[1], sys.argv[2]
VOLATILE = re.compile(r'wall|real_time_factor|checksum|elapsed|per_slice|git|commit|timestamp|started|finished_at|host|rate|speed|_ms$|_s$|_us$|seconds_per|ticks_per_second', re.I)
def scrub(v):
    if isinstance(v, dict):
        return {k: scrub(x) for k, x in v.items() if not VOLATILE.search(k)}
    if isinstance(v, list):
        return [scrub(x) for x in v]
    if isinstance(v, str):
        return re.sub(r'\d+(\.\d+)?x real time', 'Nx real time', v)
    return v
def mask(s):
    s = re.sub(rb'git [0-9a-f]{7,40}(\+dirty)?', b'git REV', s)
    s = re.sub(rb'== \S+/rollover ', b'== BIN ', s)
    s = re.sub(rb'\d+(\.\d+)?\s*(s|ms|min|x|it/s)\b', b'T', s)
    s = re.sub(rb'\d+\.\d+', b'N', s)
    return re.sub(rb'[ \t]+T\b', b' T', s)
bad = 0
for d, _, files in os.walk(A):
    for f in sorted(files):
        pa = os.path.join(d, f); rel = os.path.relpath(pa, A); pb = os.path.join(B, rel)
        if not os.path.exists(pb):
            print("missing", rel); bad += 1; continue
        a, b = open(pa, 'rb').read().replace(os.path.abspath(A).encode(), b'OUT'), open(pb, 'rb').read().replace(os.path.abspath(B).encode(), b'OUT')
        if a == b: continue
        if f.endswith('.json'):
            try:
                ja, jb = scrub(json.loads(a)), scrub(json.loads(b))
                if ja == jb and list(json.loads(a).keys() if isinstance(json.loads(a), dict) else []) == list(json.loads(b).keys() if isinstance(json.loads(b), dict) else []):
                    continue
            except Exception:
                pass
        if f in ('log.txt',) or f.endswith('.log') or f.endswith('.html') or f.endswith('.slurm'):
            if mask(a) == mask(b): continue
        print("differs", rel, len(a), len(b)); bad += 1
for d, _, files in os.walk(B):
    for f in files:
        rel = os.path.relpath(os.path.join(d, f), B)
        if not os.path.exists(os.path.join(A, rel)):
            print("new", rel); bad += 1
print("compare:", "identical" if bad == 0 else f"{bad} difference(s)")
sys.exit(1 if bad else 0)
