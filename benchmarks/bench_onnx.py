"""onnxruntime beside skdroso: time per frame of the exported models, and their file sizes.

The models and rows of the resources table (:func:`skdroso._bench.fly_models`,
bare classifiers fitted on 1000 random rows of 2048 pixels, queried with the
same rows plus noise), each exported with :func:`skdroso.onnx.to_onnx` and run
by onnxruntime on one thread, timed in the same run as skdroso's ``predict``,
frame by frame and in batches of 128 rows. A last row times the pipeline from
camera frames (``ImagePreprocessor`` in the graph) on Nordland's 64 x 32 grey
frames, where ../shared/data is present.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_onnx.py
"""

import argparse
import time

import numpy as np
import onnxruntime as ort
from sklearn.pipeline import make_pipeline

from _common import DATA, header, markdown_table
from skdroso._bench import fly_models, model_size
from skdroso.datasets import load_traversal_pair
from skdroso.onnx import to_onnx
from skdroso.preprocessing import ImagePreprocessor

_BATCH = 128


def _median_ms(function, frames, n_frames):
    function(frames[:1])  # builds any lazy cache
    times = []
    for i in range(n_frames):
        start = time.perf_counter()
        function(frames[i:i + 1])
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def _batched_ms(function, frames):
    start = time.perf_counter()
    for lo in range(0, len(frames), _BATCH):
        function(frames[lo:lo + _BATCH])
    return 1e3 * (time.perf_counter() - start) / len(frames)


def _session(onx):
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    return ort.InferenceSession(onx.SerializeToString(), options,
                                providers=["CPUExecutionProvider"])


def measure(name, model, frames, n_frames, sample):
    onx = to_onnx(model, sample)
    session = _session(onx)
    input_name = session.get_inputs()[0].name

    def run(x):
        return session.run(["label"], {input_name: x})[0]

    frames_in = np.asarray(frames)
    same = float(np.mean(run(frames_in[:_BATCH]) == model.predict(frames[:_BATCH])))
    row = {"method": name, "same_labels": same}
    skdroso_ms, ort_ms, skdroso_b, ort_b = [], [], [], []
    for _ in range(3):  # interleaved, so both see the same machine load
        skdroso_ms.append(_median_ms(model.predict, frames, n_frames))
        ort_ms.append(_median_ms(run, frames_in, n_frames))
        skdroso_b.append(_batched_ms(model.predict, frames))
        ort_b.append(_batched_ms(run, frames_in))
    row.update(
        skdroso_ms=np.median(skdroso_ms), ort_ms=np.median(ort_ms),
        skdroso_batched=np.median(skdroso_b), ort_batched=np.median(ort_b),
        onnx_mb=len(onx.SerializeToString()) / 1e6,
        model_mb=model_size(model)[0] / 1e6,
    )
    row["ratio"] = row["ort_ms"] / row["skdroso_ms"]
    print(f"  {name}: skdroso {row['skdroso_ms']:.3f} ms, onnxruntime {row['ort_ms']:.3f} ms",
          flush=True)
    return row


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-places", type=int, default=1000)
    parser.add_argument("--n-pixels", type=int, default=2048)
    parser.add_argument("--n-estimators", type=int, default=64)
    parser.add_argument("--n-frames", type=int, default=50, help="frames timed one by one")
    parser.add_argument("--n-jobs", type=int, default=2, help="jobs of the ensemble's fit")
    args = parser.parse_args()
    print(header())
    print(f"onnxruntime {ort.__version__}, one intra-op thread")
    rng = np.random.default_rng(0)
    X = rng.random((args.n_places, args.n_pixels), dtype=np.float32)
    y = np.arange(args.n_places)
    X_query = X + np.float32(0.05) * rng.standard_normal(X.shape, dtype=np.float32)
    models = fly_models(n_estimators=args.n_estimators, random_state=0, n_jobs=args.n_jobs,
                        images=False)
    rows = []
    for name, model in models.items():
        model.fit(X, y)
        rows.append(measure(name, model, X_query, args.n_frames, None))
    if DATA.is_dir():
        data = load_traversal_pair(DATA / "nordland/summer", DATA / "nordland/winter",
                                   places=range(1000, 1000 + args.n_places))
        pipe = make_pipeline(ImagePreprocessor(), models[f"Voting ({args.n_estimators})"])
        pipe.fit(data.X_reference, data.y_reference)
        frames = np.stack(data.X_query)
        rows.append(measure(f"Voting ({args.n_estimators}) from Nordland frames", pipe,
                            frames, args.n_frames, frames[:1]))
    print(
        f"\n### skdroso and onnxruntime: {args.n_places} places x {args.n_pixels} pixels\n\n"
        "ms/frame: one frame per call, median of "
        f"{args.n_frames} frames, median of 3 interleaved repeats; batched: calls of "
        f"{_BATCH} rows, per row. onnxruntime on one thread. Sizes: the .onnx file and"
        " the skdroso.io file, MB of 10**6 bytes. Same labels: share of the first "
        f"{_BATCH} queries where onnxruntime's label is skdroso's.\n"
    )
    print(markdown_table(rows, [
        ("method", "method", ""),
        ("skdroso_ms", "skdroso ms/frame", ".3f"),
        ("ort_ms", "onnxruntime ms/frame", ".3f"),
        ("ratio", "onnxruntime / skdroso", ".2f"),
        ("skdroso_batched", "skdroso batched", ".3f"),
        ("ort_batched", "onnxruntime batched", ".3f"),
        ("onnx_mb", ".onnx (MB)", ".3f"),
        ("model_mb", "skdroso.io (MB)", ".3f"),
        ("same_labels", "same labels", ".3f"),
    ]))


if __name__ == "__main__":
    main()
