"""Ablations of the voting ensemble on Nordland summer -> winter (places 1000-1999).

PR-AUC (both recall conventions) and recall@1, tolerance 1, default
preprocessing (``ImagePreprocessor()``), random_state 0, against

- ensemble size (1 ... 128 members, vote range 0.5),
- vote range (0, 1, 3, 10 places; 0.05 ... 1.0 of the places; None), 64 members,
- neurons per member (32 ... 512), ``--neuron-members`` members (default 32).

Economy: every fit goes through ``VotingDrosoEnsemble(memory=...)``, a joblib
cache of member fits (member ``k`` depends only on ``random_state`` and ``k``),
so the size and vote range sweeps cost one 128-member fit, and the 192-neuron
point of the neuron sweep is free. Writes ``docs/images/ablation_*.png``.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_ablation.py
"""

import argparse
import tempfile
import time
from pathlib import Path

from joblib import Memory

from _common import evaluate, header, load_dataset, markdown_table
from skdroso import DrosoNetClassifier, VotingDrosoEnsemble
from skdroso._core.vote import resolve_vote_range

IMAGES = Path(__file__).resolve().parents[1] / "docs" / "images"
SIZES = (1, 2, 4, 8, 16, 32, 64, 128)
NEURONS = (32, 64, 128, 192, 256, 512)
VOTE_RANGES = (0, 1, 3, 10, 0.05, 0.1, 0.25, 0.5, 1.0, None)
COLUMNS = [
    ("recall_at_1", "recall@1", ".3f"),
    ("pr_auc_matches", "PR-AUC (matches)", ".3f"),
    ("pr_auc_queries", "PR-AUC (queries)", ".3f"),
]


def _ensemble(memory, **params):
    return VotingDrosoEnsemble(random_state=0, n_jobs=2, memory=memory, **params)


def sweep(data, memory, name, values, make):
    rows = []
    for value in values:
        start = time.perf_counter()
        row, _, _ = evaluate(make(value), *data)
        row[name] = value
        rows.append(row)
        print(f"  {name}={value!r}: recall@1 {row['recall_at_1']:.3f}, PR-AUC "
              f"{row['pr_auc_matches']:.3f} / {row['pr_auc_queries']:.3f} "
              f"({time.perf_counter() - start:.1f} s)", flush=True)
    return rows


def vote_range_label(value, n_places):
    r = resolve_vote_range(value, n_places)
    if value is None:
        return "None"
    return str(value) if isinstance(value, int) else f"{value} ({r})"


def plot(rows, key, labels, xlabel, title, path, *, log2=False):
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.4, 4.0))
    ax = figure.subplots()
    x = [row[key] for row in rows] if log2 else range(len(rows))
    for column, label, _ in COLUMNS:
        ax.plot(x, [row[column] for row in rows], marker="o", label=label)
    if log2:
        ax.set_xscale("log", base=2)
    ax.set_xticks(list(x), labels, rotation=0 if log2 else 30)
    ax.set(xlabel=xlabel, ylabel="score", title=title, ylim=(0, 1))
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110, bbox_inches="tight")
    print(f"\nplot: {path}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--neuron-members", type=int, default=32)
    parser.add_argument("--cache", default=None,
                        help="joblib cache folder of member fits (default: a temporary one)")
    args = parser.parse_args()
    print(header())
    data = load_dataset("nordland")
    n_places = len(data[1])
    with tempfile.TemporaryDirectory(prefix="skdroso-ablation-") as tmp:
        memory = Memory(args.cache or tmp, verbose=0)
        common = ("Nordland summer -> winter, places 1000-1999, tolerance 1, "
                  "ImagePreprocessor() (8x8 patches), random_state 0")

        print(f"\n### Ensemble size ({common}; vote_range 0.5, 192 neurons)\n", flush=True)
        rows = sweep(data, memory, "n_estimators", sorted(SIZES, reverse=True),
                     lambda k: _ensemble(memory, n_estimators=k))[::-1]
        print(markdown_table(rows, [("n_estimators", "members", "d"), *COLUMNS]))
        plot(rows, "n_estimators", [str(k) for k in SIZES], "members (log scale)",
             "Ensemble size", IMAGES / "ablation_size.png", log2=True)

        print(f"\n### Vote range ({common}; 64 members, 192 neurons)\n", flush=True)
        rows = sweep(data, memory, "vote_range", VOTE_RANGES,
                     lambda r: _ensemble(memory, n_estimators=64, vote_range=r))
        labels = [vote_range_label(row["vote_range"], n_places) for row in rows]
        for row, label in zip(rows, labels):
            row["label"] = label
        print(markdown_table(rows, [("label", "vote_range (r in places)", ""), *COLUMNS]))
        plot(rows, "vote_range", labels, "vote_range (resolved r in places)",
             "Vote range", IMAGES / "ablation_vote_range.png")

        k = args.neuron_members
        print(f"\n### Neurons per member ({common}; {k} members, vote_range 0.5)\n",
              flush=True)
        rows = sweep(data, memory, "n_neurons", NEURONS, lambda n: _ensemble(
            memory, n_estimators=k, estimator=DrosoNetClassifier(n_neurons=n)))
        print(markdown_table(rows, [("n_neurons", "neurons", "d"), *COLUMNS]))
        plot(rows, "n_neurons", [str(n) for n in NEURONS], "neurons (log scale)",
             f"Neurons per member ({k} members)", IMAGES / "ablation_neurons.png",
             log2=True)


if __name__ == "__main__":
    main()
