"""How fit time, predict time, model size and peak memory grow with the number of places.

DrosoNet and the voting ensemble on real Nordland places (summer -> winter,
tolerance 1; recall@1 and PR-AUC beside the costs) and on synthetic random
rows up to 20000 places (costs only). Every measurement runs in a fresh
Python process, so its peak memory is its own: the peak is the largest sum of
the resident set sizes of that process and its joblib workers, sampled every
20 ms (psutil), or the process's own ``ru_maxrss`` where psutil is missing.
``--exact-check`` also trains the ensemble with the exact (quadratic)
full-batch gradient, ``softmax_rows >= n_places``, on all Nordland places, and
prints its recall beside the linear-cost default. ``--plot`` writes the
log-log figure of ``docs/scaling.rst``.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_scaling.py \
        --exact-check --plot docs/images/scaling.png
"""

import argparse
import json
import pickle
import resource
import subprocess
import sys
import threading
import time

import numpy as np

from _common import DATA, evaluate, header, markdown_table

REAL_SIZES = (500, 1000, 2000, 3576)
SYNTHETIC_SIZES = (1000, 2000, 4000, 8000, 20000)
N_PIXELS = 2048


def _real_places(n_places):
    # all 3576 places, or a stretch from place 1000 on (past the dark tunnels
    # and the station at the start of the ride)
    return range(0, 3576) if n_places >= 3576 else range(1000, 1000 + n_places)


def _load_real(n_places):
    from skdroso.datasets import load_traversal_pair
    from skdroso.preprocessing import ImagePreprocessor

    data = load_traversal_pair(
        DATA / "nordland/summer", DATA / "nordland/winter", pairing="name",
        places=_real_places(n_places), tolerance=1,
    )
    pre = ImagePreprocessor()
    X_ref = pre.fit_transform(data.X_reference)
    return X_ref, data.y_reference, pre.transform(data.X_query), data.y_query


def _load_synthetic(n_places, n_queries):
    rng = np.random.RandomState(0)
    X_ref = rng.rand(n_places, N_PIXELS).astype(np.float32)
    picked = rng.choice(n_places, size=min(n_queries, n_places), replace=False)
    noise = 0.05 * rng.rand(len(picked), N_PIXELS).astype(np.float32)
    return X_ref, np.arange(n_places), X_ref[picked] + noise, picked


class _PeakMemory:
    """Largest total RSS of this process and its children, sampled in a thread."""

    def __init__(self, interval=0.02):
        try:
            import psutil
        except ImportError:
            self.process = None
        else:
            self.process = psutil.Process()
        self.interval, self.peak, self._stop = interval, 0, threading.Event()

    def _total(self):
        total = 0
        for proc in [self.process] + self.process.children(recursive=True):
            try:
                total += proc.memory_info().rss
            except Exception:  # a worker that just ended
                pass
        return total

    def _watch(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, self._total())
            time.sleep(self.interval)

    def cpu_seconds(self):
        """CPU time of this process and its live children (the joblib workers)."""
        if self.process is None:
            usage = resource.getrusage(resource.RUSAGE_SELF)
            return usage.ru_utime + usage.ru_stime
        total = 0.0
        for proc in [self.process] + self.process.children(recursive=True):
            try:
                times = proc.cpu_times()
            except Exception:  # a worker that just ended
                continue
            total += times.user + times.system
        return total

    def __enter__(self):
        if self.process is not None:
            self._thread = threading.Thread(target=self._watch, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        if self.process is not None:
            self._thread.join()
        else:  # Linux reports kilobytes
            self.peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _model(kind, n_members, n_jobs, softmax_rows):
    from skdroso import DrosoNetClassifier, VotingDrosoEnsemble

    member = DrosoNetClassifier(softmax_rows=softmax_rows)
    if kind == "DrosoNet":
        return member.set_params(random_state=0)
    return VotingDrosoEnsemble(member, n_estimators=n_members, n_jobs=n_jobs, random_state=0)


def measure(spec):
    """One measurement (run in its own process): a dict of figures."""
    real = spec["data"] == "nordland"
    if real:
        X_ref, y_ref, X_q, y_q = _load_real(spec["n_places"])
    else:
        X_ref, y_ref, X_q, y_q = _load_synthetic(spec["n_places"], spec["n_queries"])
    rows = spec["softmax_rows"] or 1024
    fits, fit_cpus, predicts = [], [], []
    with _PeakMemory() as memory:
        for _ in range(spec["repeats"]):
            model = _model(spec["model"], spec["members"], spec["n_jobs"], rows)
            start, cpu = time.perf_counter(), memory.cpu_seconds()
            model.fit(X_ref, y_ref)
            fits.append(time.perf_counter() - start)
            fit_cpus.append(memory.cpu_seconds() - cpu)
            # one batched prediction of all queries (and the cheap metrics)
            start = time.perf_counter()
            row, _, _ = evaluate(model, X_ref, y_ref, X_q, y_q, tolerance=1, fit=False)
            predicts.append(time.perf_counter() - start)
    return {
        **spec,
        "fit_s": float(np.median(fits)),
        "fit_cpu_s": float(np.median(fit_cpus)),
        "predict_ms": 1e3 * float(np.median(predicts)) / len(X_q),
        "size_mb": len(pickle.dumps(model, protocol=pickle.HIGHEST_PROTOCOL)) / 1e6,
        "peak_mb": memory.peak / 1e6,
        "recall_at_1": row["recall_at_1"] if real else None,
        "pr_auc": row["pr_auc_matches"] if real else None,
    }


def _run_isolated(spec):
    out = subprocess.run(
        [sys.executable, __file__, "--measure", json.dumps(spec)],
        check=True, capture_output=True, text=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


COLUMNS = [
    ("model", "model", ""),
    ("n_places", "places", "d"),
    ("fit_s", "fit (s)", ".2f"),
    ("fit_cpu_s", "fit CPU (s)", ".1f"),
    ("predict_ms", "predict (ms/frame)", ".3f"),
    ("size_mb", "model (MB)", ".2f"),
    ("peak_mb", "peak RSS (MB)", ".0f"),
    ("recall_at_1", "recall@1", ".3f"),
    ("pr_auc", "PR-AUC", ".3f"),
]


def _plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    panels = [("fit_s", "fit time (s)"), ("predict_ms", "predict time (ms/frame)"),
              ("size_mb", "model size (MB)"), ("peak_mb", "peak RSS (MB)")]
    fig, axes = plt.subplots(2, 2, figsize=(9, 7), constrained_layout=True)
    for ax, (key, label) in zip(axes.ravel(), panels):
        for (model, data), marker in zip(
            [(m, d) for m in ("DrosoNet", "ensemble") for d in ("nordland", "synthetic")],
            "os^D",
        ):
            sel = sorted((r["n_places"], r[key]) for r in rows
                         if r["model"] == model and r["data"] == data)
            if sel:
                x, y = zip(*sel)
                ax.loglog(x, y, marker=marker, label=f"{model}, {data}")
        x = np.array([500, 20000])
        if key == "fit_s":
            ref = [r[key] for r in rows if r["n_places"] == 1000 and r["model"] == "DrosoNet"]
            if ref:
                ax.loglog(x, ref[0] * x / 1000, "k:", label="linear")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("places")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.savefig(path, dpi=110)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--measure", help=argparse.SUPPRESS)
    parser.add_argument("--quick", action="store_true",
                        help="small sizes and 8 members: a smoke run of a few minutes")
    parser.add_argument("--real-sizes", type=lambda s: [int(v) for v in s.split(",")])
    parser.add_argument("--synthetic-sizes", type=lambda s: [int(v) for v in s.split(",")])
    parser.add_argument("--members", type=int, help="ensemble members (default 64)")
    parser.add_argument("--n-jobs", type=int, default=2, help="jobs of the ensemble's fit")
    parser.add_argument("--repeats", type=int, default=1, help="fits per size (median)")
    parser.add_argument("--queries", type=int, default=500,
                        help="synthetic query frames predicted (real: all queries)")
    parser.add_argument("--ensemble-max-places", type=int, default=8000,
                        help="largest synthetic size fitted as an ensemble")
    parser.add_argument("--exact-check", action="store_true",
                        help="ensemble at 3576 places: softmax_rows=1024 against exact")
    parser.add_argument("--exact-members", type=int, default=16)
    parser.add_argument("--plot", help="write the log-log figure to this PNG")
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(json.loads(args.measure))))
        return
    real = args.real_sizes or ([500, 1000] if args.quick else list(REAL_SIZES))
    synthetic = args.synthetic_sizes or (
        [1000, 2000, 4000] if args.quick else list(SYNTHETIC_SIZES))
    members = args.members or (8 if args.quick else 64)
    if not (DATA / "nordland").is_dir():
        print(f"(no real data at {DATA / 'nordland'}: synthetic sizes only)")
        real = []
    print(header())
    print(f"- ensemble: {members} members, fit with n_jobs={args.n_jobs} (loky);"
          " DrosoNet defaults (softmax_rows=1024); random_state=0\n")
    base = dict(members=members, n_jobs=args.n_jobs, repeats=args.repeats,
                n_queries=args.queries, softmax_rows=None)
    rows = []
    for data, sizes in (("nordland", real), ("synthetic", synthetic)):
        for model in ("DrosoNet", "ensemble"):
            for n in sizes:
                if model == "ensemble" and data == "synthetic" and n > args.ensemble_max_places:
                    continue
                rows.append(_run_isolated({**base, "data": data, "model": model,
                                           "n_places": n}))
                print(f"  {data} {model} {n}: fit {rows[-1]['fit_s']:.1f} s", flush=True)
    for data, title in (("nordland", "Nordland summer -> winter, tolerance 1"),
                        ("synthetic", f"synthetic random rows, {args.queries} queries")):
        picked = [r for r in rows if r["data"] == data]
        if picked:
            print(f"\n### {title}\n")
            print(markdown_table(picked, COLUMNS if data == "nordland" else COLUMNS[:-2]))
    for model in ("DrosoNet", "ensemble"):
        for key, what in (("fit_s", "fit time"), ("fit_cpu_s", "fit CPU time")):
            fit = {r["n_places"]: r[key] for r in rows
                   if r["data"] == "synthetic" and r["model"] == model}
            if 1000 in fit and 8000 in fit:
                print(f"\n{model}: {what} 8000 / 1000 synthetic places = "
                      f"{fit[8000] / fit[1000]:.1f}x (8x places)")
    if args.exact_check and real:
        n = max(real)
        checks = [_run_isolated({**base, "data": "nordland", "model": "ensemble",
                                 "n_places": n, "members": args.exact_members,
                                 "softmax_rows": rows_})
                  for rows_ in (1024, n)]
        for check, name in zip(checks, ("softmax_rows=1024 (linear)",
                                        f"softmax_rows={n} (exact, quadratic)")):
            check["model"] = f"{args.exact_members} members, {name}"
        print(f"\n### Linear-cost against exact gradient, {n} Nordland places\n")
        print(markdown_table(checks, COLUMNS))
    if args.plot:
        _plot(rows, args.plot)
        print(f"\nplot written to {args.plot}")


if __name__ == "__main__":
    main()
