"""Region members, region normalisation and multi-candidate voting: ablations and defaults.

Three data sets, default preprocessing (``ImagePreprocessor()``, 64 x 32):

- Nordland summer -> winter, places 1000-1999, tolerance 1 (``--sweep``: the
  first ``--nordland-places`` of them, 300 by default, to keep the sweep's
  fits short);
- Corridor ref -> query, 111 places, tolerance 2;
- synthetic: ``make_traversals(300, conditions={**default, "lateral": 4})``,
  the query driven 4 output pixels (an eighth of the image height) to the
  side with the parallax of a ground plane: the top third of the view
  stays, the bottom row moves by 4 pixels; tolerance 1.

``--sweep``: every region layout of ``LAYOUTS`` with ``--per-region``
members per region (the smaller counts from the cache of the largest),
both ``region_norm`` values, every ``n_candidates`` of ``CANDIDATES``,
vote_range 0.5, seeds ``--seeds``; medians over the seeds, with the lowest
and highest. Every fit goes through a joblib cache of member fits (member
``k`` depends only on ``random_state`` and ``k``), so everything but the
layouts and the largest member count costs a vote, not a fit.

``--lateral``: what region members buy under a lateral shift: the synthetic
traversal with ``lateral`` 0, 4 and 8, ``VotingDrosoEnsemble`` against the
default regions with as many members (``--per-region`` first value per
region), both ``region_norm`` values, and (``--defaults``) the two library
defaults, ``VotingDrosoEnsemble()`` and ``RegionDrosoEnsemble()``, and the
candidate default with query views (``VIEWS_CANDIDATE``); seeds ``--seeds``.

``--views``: shifted views of the images, with the default members
otherwise: ``train_shifts`` (every member also trained on its region of
the references moved sideways, uniformly or with a ground plane's parallax,
``shift_horizon=1/3``) and ``query_shifts`` (every member also reads the
query moved), on the seeds ``--seeds``; Nordland as in ``--sweep`` (the
first ``--nordland-places``). The query rows reuse the unshifted members
(cache); each ``train_shifts`` row trains its own.

``--overlaps``: the default members (3 bands, 32 each) with other
``overlap`` values, and two bands with as many members (``--rows`` picks
rows by label), on the seeds ``--seeds`` and the whole Nordland range: how
the bands' overlap trades Nordland for Corridor.

``--final``: the library defaults ``RegionDrosoEnsemble()`` against
``VotingDrosoEnsemble()`` (64 members; ``--no-baseline`` leaves it out) on
the seeds ``--seeds``, and the default members with ``region_norm=None``,
with ``query_shifts=(-4, 0, 4)``, with ``query_shifts=(-8, 0, 8)`` moved
with the ground's parallax (``shift_horizon=1/3``) and (``--candidates``) every
``n_candidates`` of ``CANDIDATES`` (votes over the cached member fits); and
the candidate default ``VIEWS_CANDIDATE`` (``overlap=0.5``, 14 members per
band, ``query_shifts=(-8, 0, 8)``, ``shift_horizon=1/3``; its own fits).

``--resources``: time per frame and file size of ``RegionDrosoEnsemble()``,
the candidate default ``VIEWS_CANDIDATE`` and ``VotingDrosoEnsemble()`` in
one run, on 1000 random places of 2048 pixels (as bench_resources.py):
``--frames`` frames, one at a time, the models in turn on each frame (all
see the same load of a shared machine), all with each ``n_jobs`` of
``--n-jobs`` (``None`` and 2), ``--repeats`` fits; medians over all frames,
and the time ratio the median of each frame's ratio to the 64-member
ensemble's on the same frame.

``--votes``: other ways of voting with the default members (issue 18's
margin): the weights of each member's candidates, other normalisations of
the regions' votes before they are added (``REGION_NORMS``), other member
counts per band and weights per band; every row votes over the same fitted
members (``--per-region`` first value per band, 48 for every count listed;
member ``k`` of a larger fit is member ``k`` of a smaller one, so a band's
first 32 are the defaults' members), on the seeds
``--seeds``; ``--cache DIR`` keeps the member fits between runs. The
candidates' windows are the numpy reference of the vote
(``_candidate_votes_numpy``) with the weights of the row; the defaults'
row gives the library's figures. The band weights ``CHECKED_BAND_WEIGHTS``
(1.5/1.5/1) are printed seed by seed beside a fitted
``RegionDrosoEnsemble(region_weights=...)`` (the same sum, in the library).

``--stages``: where a region frame's time goes, stage by stage, for
``RegionDrosoEnsemble()`` and ``VIEWS_CANDIDATE`` fitted as for
``--resources``: the members' scores (``FlyStacks.proba``: projection,
codes, logits and softmax of every member and view), the regions'
multi-candidate votes (compiled, and the numpy reference in the same run),
their standardised sum, and ``predict`` itself at ``n_jobs`` None and 2;
medians of ``--frames`` frames.

    python benchmarks/bench_region.py --sweep --seeds 0 1 2 3 4
    python benchmarks/bench_region.py --lateral --defaults --seeds 0 1 2 3 4
    python benchmarks/bench_region.py --views --seeds 0 1 2 3 4
    python benchmarks/bench_region.py --overlaps --data corridor --seeds 0 1 2 3 4 5 6 7 8 9
    python benchmarks/bench_region.py --final --seeds 0 1 2 3 4
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_region.py --resources --repeats 2
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_region.py --stages
    python benchmarks/bench_region.py --votes --data corridor --seeds 0 1 2 3 4 --per-region 48
"""

import argparse
import tempfile
import time

import numpy as np
from joblib import Memory

from _common import evaluate, header, load_dataset, markdown_table, mean_std_rows
from skdroso import RegionDrosoEnsemble, VotingDrosoEnsemble
from skdroso._core import kernels
from skdroso._core.vote import candidate_vote, standardised_sum
from skdroso._region import region_boxes
from skdroso._bench import model_size
from skdroso.datasets import make_traversals
from skdroso.datasets._synthetic import CONDITION_PRESETS
from skdroso.metrics import recall_at_1, sequential_pr_auc
from skdroso.preprocessing import ImagePreprocessor

#: name -> (regions, overlap); "none" is the whole image (the paper's members)
LAYOUTS = {
    "none (whole image)": ((1, 1), 0.0),
    "2 bands": ((2, 1), 0.0),
    "3 bands": ((3, 1), 0.0),
    "4 bands": ((4, 1), 0.0),
    "2 halves (left, right)": ((1, 2), 0.0),
    "2 x 2 grid": ((2, 2), 0.0),
    "2 bands, overlap 0.5": ((2, 1), 0.5),
    "3 bands, overlap 0.5": ((3, 1), 0.5),
    "3 bands, overlap 0.75": ((3, 1), 0.75),
    "2 x 2 grid, overlap 0.5": ((2, 2), 0.5),
    "whole + 2 bands": (((1, 1), (2, 1)), 0.0),
    "whole + 3 bands": (((1, 1), (3, 1)), 0.0),
}
CANDIDATES = (1, 2, 3, 5, 10)
NORMS = {"zscore": "zscore", "none": None}
KEYS = ("recall_at_1", "pr_auc_matches", "pr_auc_queries")
LATERAL = 4
SHIFTS = (-4, 0, 4)
GROUND = 1 / 3  # the horizon of make_traversals' lateral condition
#: the candidate default measured against the defaults (--final, --lateral
#: --defaults, --resources): narrower bands, fewer members,
#: every member also reading the query through views moved with the
#: ground's parallax
VIEWS_CANDIDATE = {"overlap": 0.5, "n_estimators_per_region": 14,
                   "query_shifts": (-8, 0, 8), "shift_horizon": GROUND}
VIEWS_CANDIDATE_LABEL = "overlap 0.5, 14 per region, (-8, 0, 8) ground"
#: label -> parameters of the shifted views (the default members otherwise)
VIEWS = {
    "none (the defaults)": {},
    "train_shifts=(-1, 0, 1)": {"train_shifts": (-1, 0, 1)},
    "train_shifts=(-4, 0, 4)": {"train_shifts": (-4, 0, 4)},
    "train_shifts=(-4, 0, 4), ground": {"train_shifts": (-4, 0, 4), "shift_horizon": GROUND},
    "query_shifts=(-1, 0, 1)": {"query_shifts": (-1, 0, 1)},
    "query_shifts=(-4, 0, 4)": {"query_shifts": (-4, 0, 4)},
    "query_shifts=(-4, 0, 4), ground": {"query_shifts": (-4, 0, 4), "shift_horizon": GROUND},
    "query_shifts=(-8, 0, 8), ground": {"query_shifts": (-8, 0, 8), "shift_horizon": GROUND},
    "query_shifts=(0, 4)": {"query_shifts": (0, 4)},
    "query_shifts=(-4, 0)": {"query_shifts": (-4, 0)},
}


def synthetic(lateral=LATERAL):
    """The lateral-shift traversal, preprocessed like the real data."""
    conditions = {**CONDITION_PRESETS["default"], "lateral": lateral}
    data = make_traversals(300, conditions=conditions, random_state=0)
    pre = ImagePreprocessor()
    return (pre.fit_transform(data.X_reference), data.y_reference,
            pre.transform(data.X_query), data.y_query, data.tolerance)


def datasets(names, nordland_places=None):
    for name in names:
        if name == "synthetic":
            yield name, synthetic()
            continue
        data = load_dataset(name)
        if name == "nordland" and nordland_places:
            n = nordland_places  # the first places of 1000-1999, reference and query
            data = (data[0][:n], data[1][:n], data[2][:n], data[3][:n], data[4])
        yield name, data


def median_rows(runs, keys):
    """Median, lowest and highest of ``keys`` over runs: ``<key>`` and ``<key>_text``."""
    out = {"n_runs": len(runs)}
    for key in keys:
        values = np.array([run[key] for run in runs], dtype=float)
        out[key] = float(np.median(values))
        out[f"{key}_text"] = (
            f"{out[key]:.3f}" if len(runs) == 1
            else f"{out[key]:.3f} ({values.min():.3f}-{values.max():.3f})"
        )
    return out


MEDIAN_COLUMNS = [
    ("recall_at_1_text", "recall@1 median (min-max)", ""),
    ("pr_auc_matches_text", "PR-AUC (matches)", ""),
    ("pr_auc_queries_text", "PR-AUC (queries)", ""),
]


def runs_of(make, data, seeds):
    return [evaluate(make(seed), *data)[0] for seed in seeds]


def sweep(args):
    for name, data in datasets(args.data, args.nordland_places):
        places = len(np.unique(data[1]))
        print(f"\n### {name} ({places} places): layouts x members per region x region_norm"
              f" x candidates, seeds {args.seeds}, vote_range 0.5, medians\n", flush=True)
        rows = []
        with tempfile.TemporaryDirectory(prefix="skdroso-region-") as tmp:
            memory = Memory(tmp, verbose=0)
            for layout, (regions, overlap) in LAYOUTS.items():
                for members in sorted(args.per_region, reverse=True):
                    for norm, region_norm in NORMS.items():
                        row, start = {}, time.perf_counter()
                        for n_candidates in CANDIDATES:
                            runs = runs_of(lambda seed: RegionDrosoEnsemble(
                                regions=regions, overlap=overlap,
                                n_estimators_per_region=members, n_candidates=n_candidates,
                                region_norm=region_norm, random_state=seed, n_jobs=2,
                                memory=memory,
                            ), data, args.seeds)
                            stats = median_rows(runs, KEYS)
                            row[f"r{n_candidates}"] = stats["recall_at_1"]
                            if n_candidates in (1, 3):
                                row[f"pr{n_candidates}"] = stats["pr_auc_matches"]
                                row[f"prq{n_candidates}"] = stats["pr_auc_queries"]
                        n_regions = len(region_boxes(regions, (32, 64), overlap))
                        row.update(layout=layout, per_region=members, norm=norm,
                                   members=n_regions * members)
                        rows.append(row)
                        print(f"  {layout}, {members}/region ({n_regions * members}), {norm}:"
                              + "".join(f" r@1[{n}] {row[f'r{n}']:.3f}" for n in CANDIDATES)
                              + f", PR-AUC[1] {row['pr1']:.3f}"
                              f" ({time.perf_counter() - start:.1f} s)", flush=True)
        print()
        print(markdown_table(rows, [
            ("layout", "regions", ""), ("per_region", "per region", "d"),
            ("members", "members", "d"), ("norm", "region_norm", ""),
            *[(f"r{n}", "r@1 n=1" if n == 1 else f"n={n}", ".3f") for n in CANDIDATES],
            ("pr1", "PR-AUC n=1", ".3f"), ("pr3", "n=3", ".3f"),
            ("prq1", "PRq n=1", ".3f"), ("prq3", "n=3", ".3f"),
        ]))


def lateral(args):
    members = args.per_region[0]
    n_regions = len(region_boxes(RegionDrosoEnsemble().regions, (32, 64),
                                 RegionDrosoEnsemble().overlap))
    models = {
        f"VotingDrosoEnsemble({n_regions * members})": lambda seed: VotingDrosoEnsemble(
            n_estimators=n_regions * members, random_state=seed, n_jobs=2),
    }
    for norm, region_norm in NORMS.items():
        models[f"Region ({members}/region), {norm}"] = (
            lambda seed, region_norm=region_norm: RegionDrosoEnsemble(
                n_estimators_per_region=members, region_norm=region_norm,
                random_state=seed, n_jobs=2, memory=args.memory))
    if args.defaults:
        # the two library defaults, and the candidate default with query views
        models["VotingDrosoEnsemble() (64)"] = lambda seed: VotingDrosoEnsemble(
            random_state=seed, n_jobs=2)
        models["RegionDrosoEnsemble()"] = lambda seed: RegionDrosoEnsemble(
            random_state=seed, n_jobs=2, memory=args.memory)
        models[VIEWS_CANDIDATE_LABEL] = lambda seed: RegionDrosoEnsemble(
            random_state=seed, n_jobs=2, memory=args.memory, **VIEWS_CANDIDATE)
    rows = []
    for shift in (0, 4, 8):
        data = synthetic(shift)
        for label, make in models.items():
            row = median_rows(runs_of(make, data, args.seeds), KEYS)
            row.update(lateral=shift, method=label)
            rows.append(row)
            print(f"  lateral {shift}, {label}: {row['recall_at_1_text']},"
                  f" {row['pr_auc_matches_text']}", flush=True)
    print()
    print(markdown_table(rows, [
        ("lateral", "lateral", "d"), ("method", "method", ""), *MEDIAN_COLUMNS,
    ]))


def views(args, memory):
    for name, data in datasets(args.data, args.nordland_places):
        places = len(np.unique(data[1]))
        print(f"\n### {name} ({places} places): shifted views, seeds {args.seeds}\n", flush=True)
        rows = []
        for label, params in VIEWS.items():
            runs = runs_of(lambda seed: RegionDrosoEnsemble(
                random_state=seed, n_jobs=2, memory=memory, **params), data, args.seeds)
            row = median_rows(runs, KEYS)
            row.update(views=label, fit_s=float(np.median([run["fit_s"] for run in runs])))
            rows.append(row)
            print(f"  {label}: {row['recall_at_1_text']}, {row['pr_auc_matches_text']}"
                  f" (fit {row['fit_s']:.1f} s)", flush=True)
        print()
        print(markdown_table(rows, [
            ("views", "views", ""), *MEDIAN_COLUMNS, ("fit_s", "fit (s)", ".1f"),
        ]))

#: label -> parameters of the --overlaps rows (the defaults otherwise)
OVERLAPS = {
    **{f"3 bands, overlap {v}": {"overlap": v} for v in (0.5, 0.6, 0.7, 0.75)},
    "2 bands, overlap 0.5, 48 per region": {
        "regions": (2, 1), "overlap": 0.5, "n_estimators_per_region": 48},
}


def overlaps(args):
    rows = [label for label in OVERLAPS if not args.rows or label in args.rows]
    for name, data in datasets(args.data):
        print(f"\n### {name}: overlap of the bands, seeds {args.seeds}\n", flush=True)
        table = []
        for label in rows:
            runs = runs_of(lambda seed: RegionDrosoEnsemble(
                random_state=seed, n_jobs=2, **OVERLAPS[label]), data, args.seeds)
            row = {"layout": label, **median_rows(runs, KEYS),
                   **{f"mean_{k}": v for k, v in mean_std_rows(runs, KEYS).items()}}
            table.append(row)
            print(f"  {label}: {row['recall_at_1_text']}, {row['pr_auc_matches_text']}", flush=True)
        print()
        print(markdown_table(table, [
            ("layout", "regions", ""), *MEDIAN_COLUMNS[:2],
            ("mean_recall_at_1_text", "recall@1 mean ± std", ""), ("n_runs", "runs", "d"),
        ]))


def final(args, memory):
    models = {
        "VotingDrosoEnsemble() (64 members)": lambda seed: VotingDrosoEnsemble(
            random_state=seed, n_jobs=2),
    }
    if not args.baseline:
        del models["VotingDrosoEnsemble() (64 members)"]
    # the defaults, then the default members voting otherwise (from the cache)
    variants = {"RegionDrosoEnsemble()": {}, "region_norm=None": {"region_norm": None},
                f"query_shifts={SHIFTS}": {"query_shifts": SHIFTS},
                "query_shifts=(-8, 0, 8), ground": {"query_shifts": (-8, 0, 8),
                                                    "shift_horizon": GROUND},
                VIEWS_CANDIDATE_LABEL: VIEWS_CANDIDATE}
    default = RegionDrosoEnsemble().n_candidates
    for n in CANDIDATES if args.candidates else ():
        if n != default:
            variants[f"n_candidates={n}"] = {"n_candidates": n}
    for label, params in variants.items():
        models[label] = lambda seed, params=params: RegionDrosoEnsemble(
            random_state=seed, n_jobs=2, memory=memory, **params)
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
            rows.append({"method": label, **median_rows(runs, KEYS),
                         **{f"mean_{k}": v for k, v in mean_std_rows(runs, KEYS).items()}})
        print()
        print(markdown_table(rows, [
            ("method", "method", ""), *MEDIAN_COLUMNS,
            ("mean_recall_at_1_text", "recall@1 mean ± std", ""), ("n_runs", "runs", "d"),
        ]))


def resources(args):
    """Time per frame, interleaved frame by frame so that both models see the same load.

    Every ``--n-jobs`` setting (``None`` and 2 by default) times both models
    with that ``n_jobs``, on the same fitted models and frames.
    """
    labels = ("VotingDrosoEnsemble() (64 members)", "RegionDrosoEnsemble()",
              VIEWS_CANDIDATE_LABEL)
    settings = [None if v == "None" else int(v) for v in args.n_jobs]
    times = {(label, n): [] for label in labels for n in settings}
    sizes = {label: [] for label in labels}
    for repeat in range(args.repeats):
        rng = np.random.RandomState(repeat)
        X = rng.rand(1000, 2048).astype(np.float32)
        y = np.arange(1000)
        queries = (X + 0.1 * rng.rand(*X.shape)).astype(np.float32)
        models = [VotingDrosoEnsemble(random_state=repeat, n_jobs=2).fit(X, y),
                  RegionDrosoEnsemble(random_state=repeat, n_jobs=2).fit(X, y),
                  RegionDrosoEnsemble(random_state=repeat, n_jobs=2,
                                      **VIEWS_CANDIDATE).fit(X, y)]
        for label, model in zip(labels, models):
            model.predict(queries[:1])  # builds the stacks
            sizes[label].append(model_size(model)[0] / 1e6)
        for n_jobs in settings:
            for model in models:
                model.set_params(n_jobs=n_jobs)  # outside the timed calls
            for i in range(args.frames):
                for label, model in zip(labels, models):
                    start = time.perf_counter()
                    model.predict(queries[i : i + 1])
                    times[label, n_jobs].append(1e3 * (time.perf_counter() - start))
            print(f"  repeat {repeat}, n_jobs={n_jobs}: " + ", ".join(
                f"{label} {np.median(times[label, n_jobs][-args.frames:]):.2f} ms"
                for label in labels), flush=True)
    table = []
    for n_jobs in settings:
        base = np.array(times[labels[0], n_jobs])
        for label, model in zip(labels, models):
            frames, mb = np.array(times[label, n_jobs]), float(np.median(sizes[label]))
            # the ratio of each frame to the 64-member ensemble's on the same
            # frame (the two ran back to back): robust to the load changing
            # between frames and repeats, where a ratio of medians is not
            table.append({"method": label, "n_jobs": str(n_jobs),
                          "members": len(model.estimators_), "ms": float(np.median(frames)),
                          "mb": mb, "ms_ratio": float(np.median(frames / base)),
                          "mb_ratio": mb / float(np.median(sizes[labels[0]]))})
    print()
    print(markdown_table(table, [
        ("method", "method", ""), ("n_jobs", "n_jobs", ""), ("members", "members", "d"),
        ("ms", "ms/frame", ".2f"), ("ms_ratio", "time vs 64 (paired)", ".2f"),
        ("mb", "size (MB)", ".3f"),
        ("mb_ratio", "size vs 64", ".2f"),
    ]))


def _median_ms(function, frames):
    """Median milliseconds of ``function(frame)`` over the rows of ``frames``, one at a time."""
    times = []
    for i in range(len(frames)):
        start = time.perf_counter()
        function(frames[i : i + 1])
        times.append(1e3 * (time.perf_counter() - start))
    return float(np.median(times))


def stages(args):
    """Where a region frame's time goes: scores, votes, standardised sum, predict."""
    rng = np.random.RandomState(0)
    X = rng.rand(1000, 2048).astype(np.float32)
    queries = (X[: args.frames] + 0.1 * rng.rand(args.frames, 2048)).astype(np.float32)
    rows = []
    for label, params in (("RegionDrosoEnsemble()", {}),
                          (VIEWS_CANDIDATE_LABEL, VIEWS_CANDIDATE)):
        model = RegionDrosoEnsemble(random_state=0, n_jobs=2, **params).fit(X, np.arange(1000))
        model.set_params(n_jobs=None)
        model.predict(queries[:1])  # builds the stacks
        regions = np.tile(model.member_regions_, len(model.query_shifts))
        r, n = model.vote_range_, model.n_candidates
        scores = model._member_scores(queries[:1])

        def votes(_):
            return [candidate_vote(scores[regions == g], r, n) for g in range(len(model.regions_))]

        with kernels.backend("numpy"):
            numpy_votes = _median_ms(votes, queries)
        done = votes(None)
        times = {
            "members' scores (all views)": _median_ms(model._member_scores, queries),
            "regions' votes, compiled": _median_ms(votes, queries),
            "regions' votes, numpy reference": numpy_votes,
            "standardised sum": _median_ms(lambda _: standardised_sum(done), queries),
            "predict, n_jobs=None": _median_ms(model.predict, queries),
        }
        model.set_params(n_jobs=2)
        times["predict, n_jobs=2"] = _median_ms(model.predict, queries)
        total = times["predict, n_jobs=None"]
        for stage, ms in times.items():
            rows.append({"model": label, "stage": stage, "ms": ms, "share": ms / total})
        print(f"  {label}: " + ", ".join(f"{k} {v:.3f}" for k, v in times.items()), flush=True)
    print()
    print(markdown_table(rows, [
        ("model", "model", ""), ("stage", "stage", ""), ("ms", "ms/frame", ".3f"),
        ("share", "of predict (n_jobs=None)", ".2f"),
    ]))


#: --votes: label -> weights w_2, w_3, ... of a member's second, third, ...
#: best places (the first has weight 1); "1/j, 3" is the defaults'
CANDIDATE_WEIGHTS = {
    "1/j, 3": (1 / 2, 1 / 3), "1 (paper)": (), "1/j, 2": (1 / 2,),
    "1/j, 5": (1 / 2, 1 / 3, 1 / 4, 1 / 5), "1/j, 10": tuple(1 / np.arange(2, 11)),
    "1/j^2, 3": (1 / 4, 1 / 9), "1/j^2, 5": (1 / 4, 1 / 9, 1 / 16, 1 / 25),
    "2^(1-j), 3": (0.5, 0.25), "2^(1-j), 5": (0.5, 0.25, 0.125, 0.0625),
    "1, 1, 1": (1.0, 1.0), "1, 0.25, 0.25": (0.25, 0.25), "1, 0.75, 0.5": (0.75, 0.5),
}


def _standardise(f, centre, spread):
    f = f.astype(np.float64)
    c, d = centre(f), spread(f)
    return np.divide(f - c, d, out=np.zeros_like(f), where=d > 0)


#: --votes: label -> the sum of the regions' votes (each (n_queries, n_places))
#: with weights per region; "zscore" is region_norm="zscore" (standardised_sum)
REGION_NORMS = {
    "zscore": lambda f: _standardise(f, lambda f: f.mean(1, keepdims=True),
                                     lambda f: f.std(1, keepdims=True)),
    "none": lambda f: f.astype(np.float64),
    "log, zscore": lambda f: _standardise(np.log(f.astype(np.float64) + 1e-6),
                                          lambda f: f.mean(1, keepdims=True),
                                          lambda f: f.std(1, keepdims=True)),
    "median, MAD": lambda f: _standardise(
        f, lambda f: np.median(f, 1, keepdims=True),
        lambda f: np.median(np.abs(f - np.median(f, 1, keepdims=True)), 1, keepdims=True)),
    "mean, max - mean": lambda f: _standardise(
        f, lambda f: f.mean(1, keepdims=True),
        lambda f: f.max(1, keepdims=True) - f.mean(1, keepdims=True)),
    "over its sum": lambda f: f.astype(np.float64) / f.sum(1, keepdims=True),
}
#: the standardised sums, shifted to start at 0 (the others are sums of votes)
SHIFTED = {"zscore", "log, zscore", "median, MAD", "mean, max - mean"}
#: --votes: members per band (top, middle, bottom), voted with the defaults' vote
BAND_COUNTS = [(32, 32, 32), (24, 32, 32), (16, 32, 32), (32, 32, 24), (32, 32, 16),
               (32, 24, 32), (40, 32, 24), (24, 32, 40), (32, 24, 40), (40, 24, 32),
               (32, 32, 48), (48, 32, 32), (32, 48, 32), (40, 32, 40), (48, 24, 48),
               (48, 16, 48), (40, 40, 40), (48, 32, 48)]
#: --votes: weights of the bands' standardised votes (top, middle, bottom)
BAND_WEIGHTS = [(1, 1, 1), (1.5, 1, 1), (1, 1, 1.5), (1, 1.5, 1), (1.5, 1, 1.5),
                (0.5, 1, 1), (1, 1, 0.5), (1, 0.5, 1), (1.25, 1, 1), (1, 1, 0.75),
                (1.5, 1.5, 1), (1.25, 1.25, 1), (1.5, 1.25, 1), (1.25, 1.5, 1)]

#: --votes: the band weights whose row is printed seed by seed and checked
#: against RegionDrosoEnsemble(region_weights=...)
CHECKED_BAND_WEIGHTS = (1.5, 1.5, 1)


def _weighted_vote(scores, r, weights):
    """candidate_vote with other weights: the range vote, then the numpy reference."""
    f = kernels.range_vote(scores, r)
    if not weights:
        return f
    return kernels._candidate_votes_numpy(
        scores, min(r, scores.shape[2]), np.asarray(weights, scores.dtype), f)


def _vote_figures(model, f, y_q, tolerance):
    best = np.argmax(f, axis=1)
    y_pred, confidence = model.classes_[best], f[np.arange(len(f)), best]
    return {"recall_at_1": recall_at_1(y_q, y_pred, tolerance=tolerance),
            "pr_auc_matches": sequential_pr_auc(y_q, y_pred, confidence, tolerance=tolerance,
                                                recall="matches")}


def cache_default(model, scores, bands):
    """The defaults' vote from the first 32 members of each band (their standardised sum)."""
    return standardised_sum([candidate_vote(scores[band[:32]], model.vote_range_, 3)
                             for band in bands])


def votes(args, memory):
    per_region = args.per_region[0]
    rows = [("counts", counts, "1/j, 3", "zscore", (1, 1, 1)) for counts in BAND_COUNTS]
    rows += [("weights", (32, 32, 32), w, norm, (1, 1, 1))
             for norm in REGION_NORMS for w in CANDIDATE_WEIGHTS]
    rows += [("band weights", (32, 32, 32), "1/j, 3", "zscore", bw) for bw in BAND_WEIGHTS]
    rows = [row for row in dict.fromkeys(rows) if max(row[1]) <= per_region
            and (not args.rows or row[0] in args.rows)]
    for name, data in datasets(args.data):
        print(f"\n### {name}: votes of the default members, seeds {args.seeds}\n", flush=True)
        X_ref, y_ref, X_q, y_q, tolerance = data
        runs = {row: [] for row in rows}
        for seed in args.seeds:
            model = RegionDrosoEnsemble(n_estimators_per_region=per_region, random_state=seed,
                                        n_jobs=2, memory=memory).fit(X_ref, y_ref)
            scores = model._member_scores(X_q)
            bands = [np.flatnonzero(model.member_regions_ == g) for g in range(3)]
            cache = {}
            for row in rows:
                _, counts, weights, norm, band_weights = row
                if (counts, weights) not in cache:
                    cache[counts, weights] = [
                        _weighted_vote(scores[band[:n]], model.vote_range_,
                                       CANDIDATE_WEIGHTS[weights])
                        for band, n in zip(bands, counts)]
                total = sum(w * REGION_NORMS[norm](f)
                            for w, f in zip(band_weights, cache[counts, weights]))
                if norm in SHIFTED:  # as standardised_sum: the lowest place at 0
                    total -= total.min(axis=1, keepdims=True)
                runs[row].append(_vote_figures(model, total, y_q, tolerance))
            default = _vote_figures(model, cache_default(model, scores, bands), y_q, tolerance)
            check = evaluate(RegionDrosoEnsemble(random_state=seed, n_jobs=2, memory=memory),
                             *data)[0]
            print(f"  seed {seed}: the defaults' row {default['recall_at_1']:.3f} /"
                  f" {default['pr_auc_matches']:.3f}, RegionDrosoEnsemble()"
                  f" {check['recall_at_1']:.3f} / {check['pr_auc_matches']:.3f}", flush=True)
            for row in rows:
                if row[0] == "band weights" and row[4] == CHECKED_BAND_WEIGHTS:
                    # the library's region_weights against the row's own sum
                    weighted = evaluate(RegionDrosoEnsemble(
                        region_weights=row[4], random_state=seed, n_jobs=2, memory=memory),
                        *data)[0]
                    print(f"  seed {seed}: band weights {'/'.join(f'{w:g}' for w in row[4])}"
                          f" row {runs[row][-1]['recall_at_1']:.3f} /"
                          f" {runs[row][-1]['pr_auc_matches']:.3f},"
                          f" RegionDrosoEnsemble(region_weights={row[4]})"
                          f" {weighted['recall_at_1']:.3f} / {weighted['pr_auc_matches']:.3f}",
                          flush=True)
        table = [{"what": row[0], "counts": "/".join(map(str, row[1])), "weights": row[2],
                  "norm": row[3], "bw": "/".join(f"{w:g}" for w in row[4]),
                  **median_rows(runs[row], KEYS[:2])} for row in rows]
        print()
        print(markdown_table(table, [
            ("what", "varied", ""), ("counts", "members per band", ""),
            ("weights", "candidate weights", ""), ("norm", "regions' votes", ""),
            ("bw", "band weights", ""), *MEDIAN_COLUMNS[:2],
        ]))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--sweep", action="store_true")
    mode.add_argument("--final", action="store_true")
    mode.add_argument("--resources", action="store_true")
    mode.add_argument("--lateral", action="store_true")
    mode.add_argument("--views", action="store_true")
    mode.add_argument("--overlaps", action="store_true")
    mode.add_argument("--stages", action="store_true")
    mode.add_argument("--votes", action="store_true")
    parser.add_argument("--data", nargs="+", default=["nordland", "corridor", "synthetic"],
                        choices=["nordland", "corridor", "synthetic"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--per-region", nargs="+", type=int, default=[16, 8])
    parser.add_argument("--nordland-places", type=int, default=300,
                        help="--sweep, --views: the first places of Nordland 1000-1999 used")
    parser.add_argument("--rows", nargs="+", default=None,
                        help="--overlaps: the labels of the rows to run (all by default);"
                        " --votes: what is varied (counts, weights, band weights)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--frames", type=int, default=300,
                        help="--resources, --stages: frames timed per model and repeat")
    parser.add_argument("--no-baseline", dest="baseline", action="store_false",
                        help="--final: leave out VotingDrosoEnsemble()")
    parser.add_argument("--candidates", action="store_true",
                        help="--final: also the default members with every n_candidates")
    parser.add_argument("--n-jobs", nargs="+", default=["None", "2"],
                        help="--resources: the n_jobs settings timed (both models alike)")
    parser.add_argument("--defaults", action="store_true",
                        help="--lateral: also the library defaults of both ensembles")
    parser.add_argument("--cache", default=None,
                        help="--votes: folder of the member fits' cache (a temporary one by default)")
    args = parser.parse_args()
    print(header())
    if args.sweep:
        sweep(args)
    elif args.stages:
        stages(args)
    elif args.overlaps:
        overlaps(args)
    elif args.votes:
        if args.cache:
            votes(args, Memory(args.cache, verbose=0))
        else:
            with tempfile.TemporaryDirectory(prefix="skdroso-region-") as tmp:
                votes(args, Memory(tmp, verbose=0))
    elif args.final or args.lateral or args.views:
        with tempfile.TemporaryDirectory(prefix="skdroso-region-") as tmp:
            if args.final:
                final(args, Memory(tmp, verbose=0))
            elif args.views:
                views(args, Memory(tmp, verbose=0))
            else:
                args.memory = Memory(tmp, verbose=0)
                lateral(args)
    else:
        resources(args)


if __name__ == "__main__":
    main()
