"""What a robot sees of a model file: size, load time, one-frame latency and memory.

DrosoNet, FlyNet and the 64-member voting ensemble, fitted with their defaults on
1000 places of 2048 pixels (random rows: sizes and times do not depend on the
pictures), saved with :func:`skdroso.io.save`. For each model it prints the
file size (and a pickle's, for comparison), the median time of
:func:`skdroso.io.load`, the first prediction after loading (which rebuilds
the projections), the median latency of predicting one frame, and the peak
memory of predicting one frame: Python allocations by ``tracemalloc`` in this
process, and the growth of the maximum resident set of a fresh process that
loads the model and predicts one frame.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_deploy.py
"""

import argparse
import json
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from _common import header, markdown_table
from skdroso import DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble
from skdroso import io

# A fresh process: resident memory after loading, then after one frame.
_CHILD = """
import json, resource, sys
import numpy as np
from skdroso import io
model = io.load(sys.argv[1])
frame = np.random.RandomState(1).rand(1, model.n_features_in_).astype(np.float32)
loaded = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
model.predict(frame)
predicted = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"loaded_kib": loaded, "predicted_kib": predicted}))
"""


def median_seconds(function, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def measure(name, model, X, folder, repeats):
    path = Path(folder) / f"{name}.skdroso"
    io.save(model, path)
    frames = X[:repeats] + np.float32(0.01)
    fresh = io.load(path)
    start = time.perf_counter()
    fresh.predict(frames[:1])
    first_ms = 1e3 * (time.perf_counter() - start)
    load_s = median_seconds(lambda: io.load(path), repeats)
    frame_iter = iter(range(repeats))
    latency_s = median_seconds(lambda: fresh.predict(frames[next(frame_iter)][None]), repeats)
    tracemalloc.start()
    fresh.predict(frames[:1])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    child = subprocess.run(
        [sys.executable, "-c", _CHILD, str(path)], capture_output=True, text=True
    )
    if child.returncode:
        sys.exit(f"the memory probe failed on {name}:\n{child.stderr}")
    rss = json.loads(child.stdout)
    return {
        "model": name,
        "file_mb": path.stat().st_size / 1e6,
        "pickle_mb": len(pickle.dumps(model)) / 1e6,
        "load_ms": 1e3 * load_s,
        "first_ms": first_ms,
        "frame_ms": 1e3 * latency_s,
        "traced_kib": peak / 1024,
        "rss_loaded_mib": rss["loaded_kib"] / 1024,
        "rss_frame_kib": rss["predicted_kib"] - rss["loaded_kib"],
    }


COLUMNS = [
    ("model", "model", ""),
    ("file_mb", "file (MB)", ".3f"),
    ("pickle_mb", "pickle (MB)", ".3f"),
    ("load_ms", "load (ms)", ".1f"),
    ("first_ms", "first frame (ms)", ".1f"),
    ("frame_ms", "one frame (ms)", ".2f"),
    ("traced_kib", "frame peak, tracemalloc (KiB)", ".0f"),
    ("rss_loaded_mib", "process RSS after load (MiB)", ".0f"),
    ("rss_frame_kib", "RSS growth for a frame (KiB)", ".0f"),
]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--n-places", type=int, default=1000)
    parser.add_argument("--n-pixels", type=int, default=2048)
    parser.add_argument("--n-estimators", type=int, default=64)
    parser.add_argument("--n-jobs", type=int, default=2, help="jobs of the ensemble's fit")
    args = parser.parse_args()
    print(header())
    rng = np.random.RandomState(0)
    X = rng.rand(args.n_places, args.n_pixels).astype(np.float32)
    y = np.arange(args.n_places)
    models = {
        "DrosoNet": DrosoNetClassifier(random_state=0),
        "FlyNet": FlyNetClassifier(random_state=0),
        f"ensemble of {args.n_estimators}": VotingDrosoEnsemble(
            n_estimators=args.n_estimators, n_jobs=args.n_jobs, random_state=0
        ),
    }
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name, model in models.items():
            start = time.perf_counter()
            model.fit(X, y)
            print(f"  fitted {name} in {time.perf_counter() - start:.1f} s", flush=True)
            rows.append(measure(name, model, X, folder, args.repeats))
    print(
        f"\n{args.n_places} places x {args.n_pixels} pixels; medians of {args.repeats}"
        " repeats; MB = 10^6 bytes.\n"
    )
    print(markdown_table(rows, COLUMNS))


if __name__ == "__main__":
    main()
