"""``skdroso tune``: grid-search the ensemble's members and vote range on two folders."""

import tempfile
from pathlib import Path

import numpy as np
from joblib import Memory
from sklearn.model_selection import GridSearchCV
from sklearn.pipeline import make_pipeline

from .._bench import markdown_table
from .._ensemble import VotingDrosoEnsemble
from .._progress import Progress
from .._utils.files import check_model_destination
from ..metrics import make_sequential_pr_scorer
from ..model_selection import TraversalSplit, refit_on_reference
from .common import (
    EVALUATION_COLUMNS,
    RECALL,
    CommandError,
    model_io,
    preprocessor_for,
    read_pair,
    show_progress,
    stage_messages,
)
from .options import (
    add_pattern,
    add_places,
    add_preprocessing_options,
    add_reference,
    count,
    job_count,
    list_of,
    parse_vote_range,
    subparser,
)


_TUNING_METRICS = ("recall_at_1", "recall_at_5", "recall_at_100_precision", "pr_auc")


class _CountingScorer:
    """A scorer that advances a progress count each time it scores a candidate."""

    def __init__(self, scorer, progress):
        self.scorer = scorer
        self.progress = progress

    def __call__(self, estimator, X, y):
        score = self.scorer(estimator, X, y)
        self.progress.update()
        return score


def _tuning_scorers(tolerance, n_places):
    scorers = {"recall_at_1": make_sequential_pr_scorer(tolerance=tolerance,
                                                         metric="recall_at_1")}
    if n_places > 5:
        scorers["recall_at_5"] = make_sequential_pr_scorer(
            tolerance=tolerance, metric="recall_at_k", k=5
        )
    scorers["recall_at_100_precision"] = make_sequential_pr_scorer(
        tolerance=tolerance, recall=RECALL, metric="recall_at_100_precision"
    )
    scorers["pr_auc"] = make_sequential_pr_scorer(tolerance=tolerance, recall=RECALL)
    return scorers


def run_tune(args):
    if args.out is not None:
        check_model_destination(args.out)  # a typo in --out costs no search
    data, pairing, why = read_pair(args)
    n_reference = len(data.y_reference)
    grid = {"n_estimators": args.n_estimators, "vote_range": args.vote_range}
    n_candidates = len(args.n_estimators) * len(args.vote_range)
    print(
        f"skdroso tune: {n_reference} reference places from '{args.reference}', "
        f"{len(data.y_query)} queries from '{args.query}' (paired by {pairing}, "
        f"{why}); {n_candidates} settings of the voting ensemble, trained on the "
        "reference and scored on the query (TraversalSplit), members cached so "
        f"each is trained once; the best by {args.refit} is chosen.\n"
    )
    preprocessor = preprocessor_for(args)
    stage_messages(args)("preprocessing the images ...")
    X = preprocessor.fit_transform(list(data.X_reference) + list(data.X_query))
    y = np.concatenate([data.y_reference, data.y_query])
    scorers = _tuning_scorers(args.tolerance, n_reference)
    if args.refit not in scorers:
        raise CommandError(f"--refit {args.refit} needs more than 5 places.")
    last = list(scorers)[-1]
    with tempfile.TemporaryDirectory(prefix="skdroso-tune-") as cache, Progress(
        n_candidates, "skdroso: settings scored", enabled=show_progress(args)
    ) as progress:
        scorers[last] = _CountingScorer(scorers[last], progress)
        ensemble = VotingDrosoEnsemble(
            random_state=args.random_state, n_jobs=args.n_jobs,
            memory=Memory(cache, verbose=0),
        )
        search = GridSearchCV(
            ensemble, grid, cv=TraversalSplit(n_reference=n_reference),
            scoring=scorers, refit=False, error_score="raise",
        ).fit(X, y)
        results = search.cv_results_
        rows = [
            {
                "n_estimators": params["n_estimators"],
                "vote_range": str(params["vote_range"]).lower(),
                **{key: results[f"mean_test_{key}"][i] for key in scorers},
                "rank": int(results[f"rank_test_{args.refit}"][i]),
            }
            for i, params in enumerate(results["params"])
        ]
        best = results["params"][int(np.argmin(results[f"rank_test_{args.refit}"]))]
        model = None
        if args.out is not None:
            stage_messages(args)("fitting the chosen setting on the reference ...")
            model = make_pipeline(preprocessor, refit_on_reference(
                search, X, y, metric=args.refit
            ))
    columns = [("n_estimators", "members", "d"), ("vote_range", "vote range", "")] + [
        column for column in EVALUATION_COLUMNS if column[0] in scorers
    ] + [("rank", f"rank ({args.refit})", "d")]
    print(
        f"tolerance {args.tolerance} place(s); R@100P and PR-AUC in the recall "
        f'convention "{RECALL}".\n'
    )
    print(markdown_table(rows, columns))
    vote_range = str(best["vote_range"]).lower()
    size = "x".join(map(str, args.size))
    patch = "none" if args.patch_size is None else args.patch_size
    print(
        f"\nbest by {args.refit}: {best['n_estimators']} members, vote range "
        f"{vote_range}. The same model from the reference alone:\n"
        f"  skdroso train --reference {args.reference} --out MODEL --n-estimators "
        f"{best['n_estimators']} --vote-range {vote_range} --size {size} "
        f"--patch-size {patch} --random-state {args.random_state}"
        + (f" --places {args.places.start or ''}:{args.places.stop or ''}"
           if args.places is not None else "")
    )
    if model is not None:
        model_io.save(model, args.out)
        print(f"saved to {args.out} ({Path(args.out).stat().st_size} bytes)")
    return 0


def add_tune_parser(subparsers):
    """The ``tune`` command's parser."""
    tune = subparser(
        subparsers, "tune", "grid-search the ensemble's members and vote range",
        "Grid-search the voting ensemble's number of members and vote range on "
        "a reference and a query folder: every setting is trained on the "
        "reference and scored on the query (recall@1, recall@5, R@100P, PR-AUC), "
        "with a cache so that each member is trained once. Prints the table of "
        "settings, the best by --refit, and the 'skdroso train' command that "
        "fits it; --out also saves it, fitted on the reference only.",
        run_tune,
    )
    add_reference(tune)
    tune.add_argument("--query", required=True, metavar="DIR", help="Folder of query images.")
    tune.add_argument(
        "--tolerance", type=count(0), required=True, metavar="N",
        help="Frame tolerance in places (see 'skdroso evaluate --help').",
    )
    tune.add_argument(
        "--n-estimators", type=list_of(count(1)), default=[16, 32, 64],
        metavar="N,N,...", help="Numbers of members to try (default 16,32,64).",
    )
    tune.add_argument(
        "--vote-range", type=list_of(parse_vote_range), default=[0, 0.1, 0.5, None],
        metavar="R,R,...",
        help="Vote ranges to try, each as for 'skdroso train' (default "
        "0,0.1,0.5,none).",
    )
    tune.add_argument(
        "--refit", choices=_TUNING_METRICS, default="recall_at_1",
        help="The figure the chosen setting is best at (default recall_at_1: "
        "the share of queries placed correctly, what a robot that acts on every "
        "match needs; recall_at_100_precision for loop closure with no false "
        "match; pr_auc, the paper's figure, rewards confident rankings over "
        "correct places).",
    )
    tune.add_argument(
        "--out", metavar="FILE",
        help="Also save the chosen setting, fitted on the reference only.",
    )
    tune.add_argument(
        "--pairing", choices=("auto", "name", "index"), default="auto",
        help="How query images are matched to places (see 'skdroso evaluate --help').",
    )
    add_places(tune, "; only the paired query images are used")
    add_pattern(tune)
    tune.add_argument(
        "--random-state", type=int, default=0, metavar="SEED",
        help="Seed of the ensemble (default 0).",
    )
    tune.add_argument(
        "--n-jobs", type=job_count, default=None, metavar="N",
        help="Parallel jobs for the members' fits (default 1).",
    )
    add_preprocessing_options(tune)
