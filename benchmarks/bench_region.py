"""Region members and multi-candidate voting: ablations and the final defaults.

Three data sets, default preprocessing (``ImagePreprocessor()``, 64 x 32):

- Nordland summer -> winter, places 1000-1999, tolerance 1;
- Corridor ref -> query, 111 places, tolerance 2;
- synthetic: ``make_traversals(300, conditions={**default, "lateral": 4})``,
  the query driven 4 output pixels to the side of the reference (an eighth
  of the image height), tolerance 1.

``--sweep``: every region layout of ``LAYOUTS`` with ``--members`` members
per region (and fewer, from the same cache), every ``n_candidates`` of
``CANDIDATES``, vote_range 0.5, seeds ``--seeds``. Every fit goes through a
joblib cache of member fits (member ``k`` depends only on ``random_state``
and ``k``), so the candidate and member sweeps cost one fit per layout.

``--final``: the library defaults ``RegionDrosoEnsemble()`` against
``VotingDrosoEnsemble()`` (64 members; ``--no-baseline`` leaves it out) on
the seeds ``--seeds``; ``--candidates`` adds the default members voting with
every ``n_candidates`` of ``CANDIDATES`` (from a cache of the member fits).

``--resources``: time per frame and file size of ``RegionDrosoEnsemble()``
and ``VotingDrosoEnsemble()`` in one run, on 1000 random places of 2048
pixels (as bench_resources.py): ``--frames`` frames, one at a time, the two
models in turn on each frame (both see the same load of a shared machine),
``--repeats`` fits; medians over all frames.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_region.py --sweep
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_region.py --final --seeds 0 1 2 3 4
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_region.py --resources --repeats 2
"""

import argparse
import tempfile
import time

import numpy as np
from joblib import Memory

from _common import SPREAD_COLUMNS, evaluate, header, load_dataset, markdown_table, mean_std_rows
from skdroso import RegionDrosoEnsemble, VotingDrosoEnsemble
from skdroso._bench import model_size, ms_per_frame
from skdroso.datasets import make_traversals
from skdroso.datasets._synthetic import CONDITION_PRESETS
from skdroso.preprocessing import ImagePreprocessor

#: name -> (regions, overlap); "none" is the whole image (the paper's members)
LAYOUTS = {
    "none (whole image)": ((1, 1), 0.0),
    "2 bands": ((2, 1), 0.0),
    "3 bands": ((3, 1), 0.0),
    "4 bands": ((4, 1), 0.0),
    "2 halves (left, right)": ((1, 2), 0.0),
    "2 x 2 grid": ((2, 2), 0.0),
    "3 bands, overlap 0.5": ((3, 1), 0.5),
    "2 x 2 grid, overlap 0.5": ((2, 2), 0.5),
    "whole + 2 bands": (((1, 1), (2, 1)), 0.0),
    "whole + 3 bands": (((1, 1), (3, 1)), 0.0),
}
CANDIDATES = (1, 2, 3, 5, 10)
KEYS = ("recall_at_1", "pr_auc_matches", "pr_auc_queries")
LATERAL = 4


def synthetic():
    """The lateral-shift traversal, preprocessed like the real data."""
    conditions = {**CONDITION_PRESETS["default"], "lateral": LATERAL}
    data = make_traversals(300, conditions=conditions, random_state=0)
    pre = ImagePreprocessor()
    return (pre.fit_transform(data.X_reference), data.y_reference,
            pre.transform(data.X_query), data.y_query, data.tolerance)


def datasets(names):
    for name in names:
        yield name, synthetic() if name == "synthetic" else load_dataset(name)


def sweep(args):
    for name, data in datasets(args.data):
        print(f"\n### {name}: layouts x members per region x candidates, "
              f"seeds {args.seeds}, vote_range 0.5\n", flush=True)
        rows = []
        with tempfile.TemporaryDirectory(prefix="skdroso-region-") as tmp:
            memory = Memory(tmp, verbose=0)
            for layout, (regions, overlap) in LAYOUTS.items():
                for members in sorted(args.per_region, reverse=True):
                    for n_candidates in CANDIDATES:
                        runs, start = [], time.perf_counter()
                        for seed in args.seeds:
                            model = RegionDrosoEnsemble(
                                regions=regions, overlap=overlap,
                                n_estimators_per_region=members, n_candidates=n_candidates,
                                random_state=seed, n_jobs=2, memory=memory,
                            )
                            runs.append(evaluate(model, *data)[0])
                        row = mean_std_rows(runs, KEYS)
                        n_regions = len(model.regions_)
                        row.update(layout=layout, per_region=members, n_candidates=n_candidates,
                                   members=n_regions * members)
                        rows.append(row)
                        print(f"  {layout}, {members}/region ({n_regions * members}),"
                              f" {n_candidates} cand.: recall@1 {row['recall_at_1_text']},"
                              f" PR-AUC {row['pr_auc_matches_text']} /"
                              f" {row['pr_auc_queries_text']}"
                              f" ({time.perf_counter() - start:.1f} s)", flush=True)
        print()
        print(markdown_table(rows, [
            ("layout", "regions", ""), ("per_region", "per region", "d"),
            ("members", "members", "d"), ("n_candidates", "candidates", "d"),
            *SPREAD_COLUMNS,
        ]))


def final(args, memory):
    models = {
        "VotingDrosoEnsemble() (64 members)": lambda seed: VotingDrosoEnsemble(
            random_state=seed, n_jobs=2),
    }
    if not args.baseline:
        del models["VotingDrosoEnsemble() (64 members)"]
    # the defaults, and the default members with other n_candidates (from the cache)
    default = RegionDrosoEnsemble().n_candidates
    for n in sorted(CANDIDATES if args.candidates else [default], key=lambda n: n != default):
        label = "RegionDrosoEnsemble()" + ("" if n == default else f", n_candidates={n}")
        models[label] = lambda seed, n=n: RegionDrosoEnsemble(
            n_candidates=n, random_state=seed, n_jobs=2, memory=memory)
    for name, data in datasets(args.data):
        print(f"\n### {name}: defaults, seeds {args.seeds}\n", flush=True)
        rows = []
        for label, make in models.items():
            runs = []
            for seed in args.seeds:
                row = evaluate(make(seed), *data)[0]
                print(f"  {label}, seed {seed}: recall@1 {row['recall_at_1']:.3f}, PR-AUC"
                      f" {row['pr_auc_matches']:.3f} / {row['pr_auc_queries']:.3f}"
                      f" (fit {row['fit_s']:.1f} s)", flush=True)
                runs.append(row)
            rows.append({"method": label, **mean_std_rows(runs, (*KEYS, "fit_s"))})
        print()
        print(markdown_table(rows, [
            ("method", "method", ""), *SPREAD_COLUMNS, ("fit_s", "fit (s, mean)", ".1f"),
            ("n_runs", "runs", "d"),
        ]))


def resources(args):
    """Time per frame, interleaved frame by frame so that both models see the same load."""
    labels = ("VotingDrosoEnsemble() (64 members)", "RegionDrosoEnsemble()")
    times = {label: [] for label in labels}
    sizes = {label: [] for label in labels}
    for repeat in range(args.repeats):
        rng = np.random.RandomState(repeat)
        X = rng.rand(1000, 2048).astype(np.float32)
        y = np.arange(1000)
        queries = (X + 0.1 * rng.rand(*X.shape)).astype(np.float32)
        models = [VotingDrosoEnsemble(random_state=repeat, n_jobs=2).fit(X, y),
                  RegionDrosoEnsemble(random_state=repeat, n_jobs=2).fit(X, y)]
        for label, model in zip(labels, models):
            model.predict(queries[:1])  # builds the stacks
            sizes[label].append(model_size(model)[0] / 1e6)
        for i in range(args.frames):
            for label, model in zip(labels, models):
                start = time.perf_counter()
                model.predict(queries[i : i + 1])
                times[label].append(1e3 * (time.perf_counter() - start))
        print(f"  repeat {repeat}: " + ", ".join(
            f"{label} {np.median(times[label][-args.frames:]):.2f} ms" for label in labels),
            flush=True)
    table, base = [], None
    for label, model in zip(labels, models):
        ms, mb = float(np.median(times[label])), float(np.median(sizes[label]))
        base = base or (ms, mb)
        table.append({"method": label, "members": len(model.estimators_), "ms": ms, "mb": mb,
                      "ms_ratio": ms / base[0], "mb_ratio": mb / base[1]})
    print()
    print(markdown_table(table, [
        ("method", "method", ""), ("members", "members", "d"), ("ms", "ms/frame", ".2f"),
        ("ms_ratio", "time vs 64", ".2f"), ("mb", "size (MB)", ".3f"),
        ("mb_ratio", "size vs 64", ".2f"),
    ]))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--sweep", action="store_true")
    mode.add_argument("--final", action="store_true")
    mode.add_argument("--resources", action="store_true")
    parser.add_argument("--data", nargs="+", default=["nordland", "corridor", "synthetic"],
                        choices=["nordland", "corridor", "synthetic"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--per-region", nargs="+", type=int, default=[16, 8])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--frames", type=int, default=300,
                        help="--resources: frames timed per model and repeat")
    parser.add_argument("--no-baseline", dest="baseline", action="store_false",
                        help="--final: leave out VotingDrosoEnsemble()")
    parser.add_argument("--candidates", action="store_true",
                        help="--final: also the default members with every n_candidates")
    args = parser.parse_args()
    print(header())
    if args.sweep:
        sweep(args)
    elif args.final:
        with tempfile.TemporaryDirectory(prefix="skdroso-region-") as tmp:
            final(args, Memory(tmp, verbose=0))
    else:
        resources(args)


if __name__ == "__main__":
    main()
