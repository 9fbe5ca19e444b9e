"""The measurement behind DrosoNet's training defaults (learning_rate, max_iter, batch_size).

Single members on Nordland summer -> winter, places 1000-1999, tolerance 1,
on raw pixels (``ImagePreprocessor(patch_normalization=None)``) and on the
default preprocessing (8 x 8 patch normalisation), random_state 0 and 1:
recall@1, PR-AUC (recall convention "matches") and fit time (mean of the two
seeds).

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_training_defaults.py
"""

from _common import evaluate, header, load_dataset, markdown_table, mean_std_rows
from skdroso import DrosoNetClassifier, FlyNetClassifier

CONFIGS = {
    "full batch, lr 0.01, 30 epochs (default)": dict(),
    "full batch, lr 0.01, 100 epochs": dict(max_iter=100),
    "full batch, lr 0.001, 200 epochs": dict(learning_rate=0.001, max_iter=200),
    "batch 32, lr 0.01, 30 epochs": dict(batch_size=32),
    "batch 128, lr 0.003, 10 epochs": dict(batch_size=128, learning_rate=0.003,
                                           max_iter=10),
}
SEEDS = (0, 1)


def models(seed):
    out = {f"DrosoNet, {name}": DrosoNetClassifier(random_state=seed, **params)
           for name, params in CONFIGS.items()}
    out["FlyNetClassifier() defaults (lr 0.001, 200 epochs)"] = FlyNetClassifier(
        random_state=seed)
    return out


def main():
    print(header())
    for patches, title in ((None, "raw pixels (patch_normalization=None)"),
                           (8, "default preprocessing (8x8 patch normalisation)")):
        data = load_dataset("nordland", patch_normalization=patches)
        runs = {}
        for seed in SEEDS:
            for name, model in models(seed).items():
                row, _, _ = evaluate(model, *data)
                runs.setdefault(name, []).append(row)
                print(f"  {title} seed {seed} {name}: recall@1 {row['recall_at_1']:.3f},"
                      f" PR-AUC {row['pr_auc_matches']:.3f}, fit {row['fit_s']:.1f} s",
                      flush=True)
        rows = [{"config": name, **mean_std_rows(r, ("recall_at_1", "pr_auc_matches",
                                                      "fit_s"))}
                for name, r in runs.items()]
        print(f"\n### Nordland summer -> winter, places 1000-1999, tolerance 1, {title};"
              f" mean ± std over random_state {SEEDS}\n")
        print(markdown_table(rows, [
            ("config", "configuration", ""),
            ("recall_at_1_text", "recall@1", ""),
            ("pr_auc_matches_text", "PR-AUC (matches)", ""),
            ("fit_s", "fit (s)", ".2f"),
        ]))
        print(flush=True)


if __name__ == "__main__":
    main()
