"""A sweep of crafted model files: every one refused, and what the worst refusal costs.

Starting from a real file (a pipeline of ImagePreprocessor and an 8-member
voting ensemble of 100 places), the script writes files an attacker or a
broken copy could produce, in nine families, and loads each with
:func:`skdroso.io.load`:

- ``not a model``: empty, a truncated magic, random bytes, pickles (one whose
  ``__reduce__`` names ``os.system``), a zip archive, a gzip-compressed pickle;
- ``truncated``: the real file cut at 48 places;
- ``flipped``: one byte of the real file changed, at 48 places;
- ``prefix``: format versions 0, 2 and 2**32 - 1, declared header lengths of
  2**63, 2**40 and one byte past the file;
- ``sizes``: a 2 GiB sparse tail after a real file, a payload longer than declared;
- ``header bombs``: 100,000 nested lists, 2**20 + 1 empty lists, a 15 MiB string;
- ``forged tree``: valid checksums, but a class outside the allow-list
  (``os.system``, LogisticRegression), an unknown parameter, attribute names
  such as ``__class__``, object arrays, a zlib bomb (10**10 bytes declared for
  100), negative shapes, offsets past the data;
- ``forged state``: valid checksums and allowed classes, but a state no fit
  produces (NaN scales, more active neurons than neurons, ``n_neurons=10**7``
  against 192 rows of weights, a huge ``vote_range_``, a missing or foreign
  member, another pipeline width, rows of 2**25 pixels, projections of 2**31
  pixel indices);
- ``machine-local``: settings that name the saving machine (a cache folder
  beside a crafted ``output.pkl``, ``n_jobs=200``): these load, with the
  settings reset to their defaults, and the crafted pickle is never read.

For each family it prints the number of files, how many were refused with
:class:`~skdroso.exceptions.ModelFileError` (any other outcome is listed),
and the worst time and peak memory of one load (Python and numpy allocations,
by ``tracemalloc``, which adds its own overhead to the times).

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_hostile_files.py
"""

import gzip
import hashlib
import io as bytes_io
import json
import os
import pickle
import struct
import tempfile
import time
import tracemalloc
import zipfile
from pathlib import Path

import joblib
import numpy as np
from sklearn.pipeline import make_pipeline

from _common import header, markdown_table
from skdroso import VotingDrosoEnsemble, io
from skdroso.exceptions import ModelFileError
from skdroso.preprocessing import ImagePreprocessor

N_PLACES, N_MEMBERS = 100, 8
COLUMNS = [
    ("family", "family", ""),
    ("files", "files", "d"),
    ("refused", "refused", "d"),
    ("loaded_reset", "loaded, settings reset", "d"),
    ("worst_ms", "worst time (ms)", ".1f"),
    ("worst_mb", "worst peak memory (MB)", ".2f"),
]


class _Shell:
    """Unpickling this would run a shell command (the file is never unpickled)."""

    def __reduce__(self):
        return (os.system, ("echo this should never run",))


def fitted_pipeline():
    rng = np.random.RandomState(0)
    images = rng.randint(0, 256, (N_PLACES, 32, 64), dtype=np.uint8)
    model = make_pipeline(
        ImagePreprocessor(),
        VotingDrosoEnsemble(n_estimators=N_MEMBERS, random_state=0),
    )
    return model.fit(images, np.arange(N_PLACES)), images


def split(content):
    length = int.from_bytes(content[12:20], "little")
    return json.loads(content[52 : 52 + length]), content[52 + length :]


def repack(content, edit):
    header, payload = split(content)
    header.pop("payload")
    edit(header)
    return b"".join(io._pack(header, payload))


def ensemble_node(header):
    return header["model"]["params"]["steps"][1]["__tuple__"][1]


def member_node(header, k=0):
    return ensemble_node(header)["fitted"]["estimators_"][k]


def not_a_model():
    rng = np.random.RandomState(1)
    buffer = bytes_io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("schema.json", "{}")
    files = [b"", *(io.MAGIC[:k] for k in range(1, 8))]
    files += [rng.bytes(size) for size in (1, 2, 51, 52, 53, 100, 1000, 4096)]
    files += [pickle.dumps({"weights": [1, 2]}), pickle.dumps(_Shell()),
              buffer.getvalue(), gzip.compress(pickle.dumps(_Shell()))]
    return files


def truncated(real):
    return [real[:cut] for cut in np.linspace(1, len(real) - 1, 48).astype(int)]


def flipped(real):
    files = []
    for position in np.linspace(0, len(real) - 1, 48).astype(int):
        content = bytearray(real)
        content[position] ^= 0x5A
        files.append(bytes(content))
    return files


def prefix_lies(real):
    def prefix(version=1, length=None):
        length = int.from_bytes(real[12:20], "little") if length is None else length
        return (io.MAGIC + version.to_bytes(4, "little") + length.to_bytes(8, "little")
                + real[20:])

    return [prefix(version=0), prefix(version=2), prefix(version=2**32 - 1),
            prefix(length=2**63), prefix(length=2**40), prefix(length=len(real))]


def header_bombs(real):
    def bomb(model):
        return repack(real, lambda header: header.update(model=model))

    # written by hand: json.dumps would refuse to nest 100,000 lists
    marked = bomb("NESTED")
    length = int.from_bytes(marked[12:20], "little")
    text = marked[52 : 52 + length].replace(b'"NESTED"', b"[" * 100_000 + b"]" * 100_000)
    deep = struct.pack("<8sIQ32s", io.MAGIC, 1, len(text), hashlib.sha256(text).digest())
    return [deep + text + marked[52 + length :], bomb([[]] * (2**20 + 1)),
            bomb("x" * (15 * 2**20))]


def forged_trees(real):
    def with_member(edit):
        return repack(real, lambda header: edit(member_node(header)))

    def with_array(edit):
        return repack(real, lambda header: edit(header["arrays"][0]))

    return [
        repack(real, lambda h: h["model"].update(__estimator__="os.system")),
        with_member(lambda m: m.update(__estimator__="sklearn.linear_model.LogisticRegression")),
        with_member(lambda m: m["params"].update(n_hidden=3)),
        with_member(lambda m: m["fitted"].update(__class__="x")),
        with_member(lambda m: m["fitted"].update(_derived={})),
        with_member(lambda m: m["fitted"].update(fit="x_")),
        with_array(lambda a: a.update(dtype="|O")),
        with_array(lambda a: a.update(dtype="V8")),
        with_array(lambda a: a.update(shape=[10**10], compression="zlib")),
        with_array(lambda a: a.update(shape=[-5])),
        with_array(lambda a: a.update(offset=10**12)),
        with_array(lambda a: a.update(compression="lzma")),
        repack(real, lambda h: h.update(arrays="not a table")),
        repack(real, lambda h: h.update(model={"__tuple__": [1, 2]})),
    ]


def forged_states(model, folder):
    ensemble = model[-1]

    def saved(change):
        copy = joblib.load(joblib_path)
        change(copy)
        path = folder / "state.skdroso"
        io.save(copy, path)
        return path.read_bytes()

    joblib_path = folder / "copy.joblib"
    joblib.dump(model, joblib_path)
    member = lambda copy, k=0: copy[-1].estimators_[k]  # noqa: E731
    n_classes = len(ensemble.classes_)
    changes = [
        lambda c: setattr(member(c), "weight_scale_", np.full((), np.nan, np.float32)),
        lambda c: setattr(member(c), "weight_scale_", np.full((), -1.0, np.float32)),
        lambda c: setattr(member(c), "n_active_", 500),
        lambda c: setattr(member(c), "n_neurons", 10**7),
        lambda c: (setattr(member(c), "n_neurons", 10**7),
                   setattr(member(c), "binarize_ratio", 96 / 10**7)),
        lambda c: setattr(member(c), "intercept_", np.full(n_classes, np.inf, np.float32)),
        lambda c: setattr(member(c), "weights_", np.zeros((192, n_classes), np.float32)),
        lambda c: setattr(member(c), "projection_seed_", -3),
        lambda c: setattr(member(c), "n_features_in_", 10**12),
        lambda c: setattr(member(c), "sampling_ratio", 7.0),
        lambda c: setattr(c[-1], "vote_range_", 2**62),
        lambda c: setattr(c[-1], "estimators_", c[-1].estimators_[:3]),
        lambda c: c[-1].estimators_.__setitem__(1, ImagePreprocessor().fit()),
        lambda c: setattr(c[-1], "classes_", c[-1].classes_[::-1].copy()),
        lambda c: setattr(c[0], "size", (32, 32)),
        lambda c: (setattr(c[0], "size", (8192, 4096)), setattr(c[0], "n_features_out_", 2**25)),
        lambda c: [(setattr(m, "n_features_in_", 2**24), setattr(m, "sampling_ratio", 1.0),
                    setattr(m, "n_connections_", 2**24)) for m in c[-1].estimators_],
        lambda c: setattr(c[0], "n_features_out_", 7),
        lambda c: c.steps.reverse(),
    ]
    return [saved(change) for change in changes]


def machine_local(model, folder):
    cache = folder / "cache"
    (cache / "joblib" / "x").mkdir(parents=True)
    (cache / "joblib" / "x" / "output.pkl").write_bytes(pickle.dumps(_Shell()))
    real = (folder / "real.skdroso").read_bytes()

    def point_at_cache(header):
        ensemble_node(header)["params"].update(memory=str(cache), n_jobs=200, verbose=50)
        header["model"]["params"].update(memory=str(cache), verbose=True)

    del model
    return [repack(real, point_at_cache)]


def measure(path):
    tracemalloc.start()
    start = time.perf_counter()
    try:
        model = io.load(path)
        outcome = "loaded"
        ensemble = model[-1]
        if (ensemble.memory, ensemble.n_jobs, ensemble.verbose, model.memory) == (None, None, 0, None):
            outcome = "loaded_reset"
    except ModelFileError:
        outcome = "refused"
    except Exception as exc:  # anything else is a defect: reported, never hidden
        outcome = f"{type(exc).__name__}: {exc}"[:120]
    seconds = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return outcome, seconds, peak


def main():
    print(header())
    model, images = fitted_pipeline()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        io.save(model, folder / "real.skdroso")
        real = (folder / "real.skdroso").read_bytes()
        families = {
            "not a model": not_a_model(),
            "truncated": truncated(real),
            "flipped": flipped(real),
            "prefix": prefix_lies(real),
            "sizes": ["sparse", real + b"\x00" * 10],
            "header bombs": header_bombs(real),
            "forged tree": forged_trees(real),
            "forged state": forged_states(model, folder),
            "machine-local": machine_local(model, folder),
        }
        rows, defects, worst = [], [], (0.0, 0, "")
        path = folder / "crafted.skdroso"
        for family, files in families.items():
            counts = {"refused": 0, "loaded_reset": 0}
            worst_s = worst_bytes = 0
            for k, content in enumerate(files):
                if content == "sparse":
                    path.write_bytes(real)
                    os.truncate(path, len(real) + 2 * 2**30)
                else:
                    path.write_bytes(content)
                outcome, seconds, peak = measure(path)
                if outcome in counts:
                    counts[outcome] += 1
                else:
                    defects.append(f"{family} #{k}: {outcome}")
                if outcome == "refused":
                    worst_s, worst_bytes = max(worst_s, seconds), max(worst_bytes, peak)
                    if peak > worst[1]:
                        worst = (seconds, peak, f"{family} #{k}")
            rows.append({"family": family, "files": len(files), **counts,
                         "worst_ms": 1e3 * worst_s, "worst_mb": worst_bytes / 2**20})
    total = {key: sum(row[key] for row in rows) for key in ("files", "refused", "loaded_reset")}
    rows.append({"family": "all", **total, "worst_ms": max(r["worst_ms"] for r in rows),
                 "worst_mb": max(r["worst_mb"] for r in rows)})
    print(f"Model: ImagePreprocessor + VotingDrosoEnsemble ({N_MEMBERS} members, "
          f"{N_PLACES} places), file of {len(real)} bytes. Worst refusals: time and "
          "tracemalloc peak of one io.load (separately over the family's files).\n")
    print(markdown_table(rows, COLUMNS))
    print(f"\nLargest peak: {worst[2]} ({worst[1] / 2**20:.2f} MB, {1e3 * worst[0]:.1f} ms).")
    print("Other outcomes (defects):", "; ".join(defects) if defects else "none")
    del images


if __name__ == "__main__":
    main()
