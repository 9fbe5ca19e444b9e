"""``skdroso bench``: time and size the three models beside the paper's figures."""

from .._bench import markdown_table, resource_rows
from .._core.kernels import available as kernels_available
from .common import stage_messages
from .options import add_model_options, count, subparser


_RESOURCE_COLUMNS = [
    ("method", "method", ""),
    ("fit_s", "fit (s)", ".2f"),
    ("ms_per_frame", "ms/frame", ".2f"),
    ("ms_per_frame_batched", "ms/frame batched", ".3f"),
    ("fps", "FPS", ".0f"),
    ("fps_batched", "FPS batched", ".0f"),
    ("size_mb", "size (MB)", ".2f"),
    ("recall_at_1", "recall@1", ".3f"),
    ("pr_auc", "PR-AUC", ".3f"),
    ("paper_ms", "paper ms/frame", ".0f"),
    ("paper_fps", "paper FPS", ".0f"),
    ("paper_mb", "paper MB", ".2f"),
]


def run_bench(args):
    quick = (200, 2048, 8) if args.quick else (1000, 2048, 64)
    n_places, n_pixels, n_estimators = (
        given if given is not None else default
        for given, default in zip((args.n_places, args.n_pixels, args.n_estimators), quick)
    )
    rows = resource_rows(
        n_places, n_pixels, n_estimators=n_estimators, random_state=args.random_state,
        n_jobs=args.n_jobs, progress=stage_messages(args), peers=not args.no_peers,
    )
    print(
        f"skdroso bench: {n_places} places x {n_pixels} pixels of random rows, bare "
        f"classifiers (no image preprocessing), {n_estimators} voting members"
        + ("" if args.no_peers else
           f", beside a nearest neighbour and scikit-learn's bagging of {n_estimators}")
        + ". ms/frame: predict one row at a time, median of 50; batched: all rows in one "
        "call, per row. size: bytes of the skdroso.io file (pickle for scikit-learn "
        "models) / 10**6. recall@1 and PR-AUC: the rows with noise (sd 0.05) as "
        "queries.\n"
        "paper: Arcanjo et al. (2022), table \"Inference times and memory usage "
        "comparison\" (Ryzen 7 4000 CPU, 1000 places, 64 members).\n"
        + (
            "Compiled kernels in use.\n"
            if kernels_available()
            else "The compiled kernels did not build (no C compiler at install):"
            " numpy and scipy run inference, slower, with the same results.\n"
        )
    )
    print(markdown_table(rows, _RESOURCE_COLUMNS))
    return 0


def add_bench_parser(subparsers):
    """The ``bench`` command's parser."""
    bench = subparser(
        subparsers, "bench", "time and size the three models beside the paper's figures",
        "Fit FlyNet, DrosoNet and the voting ensemble on random rows (one per "
        "place) and print fit time, prediction time per frame (one at a time and "
        "batched), frames per second and model size, beside the paper's figures "
        "(FlyNet 1 ms / 0.26 MB, DrosoNet 1 ms / 0.19 MB, Voting 30 ms / 12.16 MB). "
        "The defaults (1000 places, 2048 pixels, 64 members) match the paper and "
        "take about two minutes on two cores (half a minute with --no-peers); "
        "a nearest neighbour and scikit-learn's bagging are measured beside them.",
        run_bench,
    )
    bench.add_argument(
        "--quick", action="store_true",
        help="Smaller defaults: 200 places, 8 members (a few seconds).",
    )
    bench.add_argument(
        "--no-peers", action="store_true",
        help="Skip the peers (a numpy cosine 1-NN, scikit-learn's 1-NN and a bagging of "
        "random projections and logistic regressions); the bagging's fit takes most "
        "of a full run.",
    )
    bench.add_argument(
        "--n-places", type=count(2), metavar="N",
        help="Number of places (default 1000; 200 with --quick).",
    )
    bench.add_argument(
        "--n-pixels", type=count(1), metavar="N",
        help="Pixels per row (default 2048, a 64 x 32 image).",
    )
    add_model_options(
        bench, n_estimators=None, n_estimators_help="default 64; 8 with --quick",
        random_state_help="Seed of the rows and of the models (default 0).",
    )
