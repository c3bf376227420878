"""Time the first HPID load (decode and cache) against the second (cache hit), in one run, and the part of the
hit spent checking the entry's recorded sizes and checksums (mjfrontal.data.cache.check).

    python benchmarks/hpid_cache.py --hpid ../shared/hpid
"""
import argparse
import tempfile
import time
from pathlib import Path

from mjfrontal.data import load_hpid
from mjfrontal.data.cache import check

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--hpid", default=None, help="the HPID folder (default $MJFRONTAL_HPID)")
args = parser.parse_args()

with tempfile.TemporaryDirectory() as cache:
    t0 = time.perf_counter()
    load_hpid(args.hpid, cache_dir=cache)
    t1 = time.perf_counter()
    faces = load_hpid(args.hpid, cache_dir=cache)
    t2 = time.perf_counter()
    (entry,) = Path(cache).glob("hpid-*")
    check(entry)
    t3 = time.perf_counter()
    size = sum(f.stat().st_size for f in entry.iterdir())
print(f"{faces.n_series} series x 93 poses, cache entry {size / 1e6:.0f} MB")
print(f"first load (decode + write cache): {t1 - t0:.2f} s")
print(f"second load (cache hit):           {t2 - t1:.2f} s")
print(f"  of which the checksum check:     {t3 - t2:.2f} s")
print(f"ratio:                             {(t1 - t0) / (t2 - t1):.0f}x")
