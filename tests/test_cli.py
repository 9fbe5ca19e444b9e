"""Tests of the command line, run as ``python -m skdroso`` in a subprocess.

The tests of the numbers the commands print call :func:`skdroso._cli.main`
in the test's process (faster), always in a temporary folder.
"""

import re
import subprocess
import sys
import tempfile

import cv2
import numpy as np
import pytest

from skdroso import DrosoNetClassifier, FlyNetClassifier, io
from skdroso._cli import main
from skdroso.datasets import load_traversal, load_traversal_pair, make_traversals
from skdroso.metrics import recall_at_1, sequential_pr_auc
from skdroso.metrics import predict_with_confidence

TABLE_HEADER = "| method "


def _run(*args, cwd=None, expect=0):
    """``python -m skdroso ARGS`` in ``cwd``, by default a fresh temporary folder."""
    with tempfile.TemporaryDirectory() as scratch:
        result = subprocess.run(
            [sys.executable, "-m", "skdroso", *map(str, args)],
            capture_output=True, text=True, cwd=scratch if cwd is None else cwd,
            timeout=120,
        )
    assert result.returncode == expect, result.stderr
    assert "Traceback" not in result.stderr
    return result


def _write_images(folder, images, names):
    folder.mkdir(parents=True, exist_ok=True)
    for image, name in zip(images, names):
        cv2.imwrite(str(folder / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return folder


@pytest.fixture(scope="module")
def traversal(tmp_path_factory):
    """A small reference and query folder, named differently (paired by index)."""
    root = tmp_path_factory.mktemp("traversal")
    data = make_traversals(16, random_state=0)
    names = [f"frame{i}.png" for i in range(16)]  # natural order: frame2 < frame10
    ref = _write_images(root / "ref", data.X_reference, names)
    query = _write_images(root / "query", data.X_query, [f"q_{n}" for n in names])
    return ref, query


@pytest.mark.parametrize(
    "command, expected",
    [
        ((), "demo"),
        (("demo",), "--n-places"),
        (("evaluate",), "--pairing"),
        (("train",), "--out"),
        (("predict",), "PATH"),
        (("tune",), "--refit"),
        (("bench",), "--quick"),
    ],
)
def test_help(command, expected):
    out = _run(*command, "--help").stdout
    assert expected in out and "examples:" in out
    assert "usage: skdroso" in out


def test_demo_writes_table_and_figure(tmp_path):
    result = _run(
        "demo", "--n-places", 40, "--n-estimators", 4, "--out-dir", tmp_path / "out"
    )
    out = result.stdout
    assert TABLE_HEADER in out and "PR-AUC" in out and "recall@1" in out
    assert 'recall convention "matches"' in out and "<= 1 place" in out
    for method in ("FlyNet", "DrosoNet", "Voting (4)", "Voting (4) + sequence"):
        assert f"| {method}" in out
    assert "last 10 frames" in out
    assert (tmp_path / "out" / "skdroso_demo_pr.png").stat().st_size > 0
    assert "fitting Voting (4)" in result.stderr


def test_demo_without_matplotlib(tmp_path):
    block = "import sys; sys.modules['matplotlib'] = None; import runpy; "
    result = subprocess.run(
        [sys.executable, "-c", block + "runpy.run_module('skdroso', run_name='__main__')",
         "demo", "--n-places", "20", "--n-estimators", "2", "-q"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert TABLE_HEADER in result.stdout and "matplotlib is not installed" in result.stdout
    assert not list(tmp_path.iterdir())


def test_evaluate_folders(traversal, tmp_path):
    ref, query = traversal
    out = _run(
        "evaluate", "--reference", ref, "--query", query, "--tolerance", 1,
        "--n-estimators", 2, "--places", "2:14", "--out-dir", tmp_path, "-q",
    ).stdout
    assert "12 reference places" in out and "paired by index" in out
    assert TABLE_HEADER in out and "| Voting (2)" in out
    assert (tmp_path / "skdroso_evaluate_pr.png").is_file()


def test_evaluate_corridor(shared_data, tmp_path):
    corridor = shared_data / "corridor"
    out = _run(
        "evaluate", "--reference", corridor / "ref", "--query", corridor / "query",
        "--tolerance", 2, "--n-estimators", 2, "--out-dir", tmp_path, "-q",
    ).stdout
    assert "111 reference places" in out and "<= 2 place" in out
    assert "| Voting (2)" in out


def test_train_predict_round_trip(traversal, tmp_path):
    ref, query = traversal
    model = tmp_path / "model.skdroso"
    out = _run(
        "train", "--reference", ref, "--out", model, "--n-estimators", 2, "-q"
    ).stdout
    assert "Voting (2) fitted on 16 places" in out and model.is_file()
    lines = _run("predict", "--model", model, query).stdout.splitlines()
    assert [line.split("\t")[0] for line in lines] == [f"q_frame{i}.png" for i in range(16)]
    assert all(0 <= int(line.split("\t")[1]) < 16 for line in lines)
    float(lines[0].split("\t")[2])
    out = _run(
        "evaluate", "--reference", ref, "--query", query, "--tolerance", 1,
        "--model", model, "--out-dir", tmp_path, "-q",
    ).stdout
    assert "loaded, not refitted" in out and "| Voting (2)" in out


def _table(stdout):
    """``{method: (PR-AUC, recall@1)}`` read from a printed table, columns by header."""
    rows, header = {}, None
    for line in stdout.splitlines():
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        if line.startswith("| method"):
            header = cells
        elif line.startswith("| ") and header and re.fullmatch(r"[0-9.]+", cells[1]):
            values = dict(zip(header, cells))
            rows[cells[0]] = (float(values["PR-AUC"]), float(values["recall@1"]))
    return rows


@pytest.mark.parametrize("choice, cls", [("flynet", FlyNetClassifier), ("drosonet", DrosoNetClassifier)])
def test_train_fits_the_chosen_model_and_predict_prints_its_places(
    traversal, tmp_path, monkeypatch, capsys, choice, cls
):
    monkeypatch.chdir(tmp_path)
    ref, query = traversal
    assert main(["train", "--reference", str(ref), "--out", "m.skdroso", "--model", choice,
                 "-q"]) == 0
    model = io.load(tmp_path / "m.skdroso")
    assert type(model[-1]) is cls
    capsys.readouterr()
    assert main(["predict", "--model", "m.skdroso", str(query)]) == 0
    lines = [line.split("\t") for line in capsys.readouterr().out.splitlines()]
    images, names = load_traversal(query)
    places, confidence = predict_with_confidence(model, images)
    np.testing.assert_array_equal(places, model.predict(images))
    assert [name for name, _, _ in lines] == names
    assert [int(place) for _, place, _ in lines] == places.tolist()
    np.testing.assert_allclose([float(c) for _, _, c in lines], confidence, rtol=1e-5)


@pytest.mark.parametrize("tolerance", [0, 3])
def test_evaluate_prints_the_scores_of_the_model(traversal, tmp_path, monkeypatch, capsys, tolerance):
    monkeypatch.chdir(tmp_path)
    ref, query = traversal
    assert main(["train", "--reference", str(ref), "--out", "m.skdroso", "--model", "drosonet",
                 "-q"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--reference", str(ref), "--query", str(query), "--tolerance",
                 str(tolerance), "--model", "m.skdroso", "-q"]) == 0
    (pr_auc, recall), = _table(capsys.readouterr().out).values()
    data = load_traversal_pair(ref, query, pairing="index", tolerance=tolerance)
    y_pred, confidence = predict_with_confidence(io.load(tmp_path / "m.skdroso"), data.X_query)
    expected_pr_auc = sequential_pr_auc(
        data.y_query, y_pred, confidence, tolerance=tolerance, recall="matches"
    )
    assert pr_auc == round(expected_pr_auc, 3)
    assert recall == round(recall_at_1(data.y_query, y_pred, tolerance=tolerance), 3)


def test_demo_prints_the_scores_of_its_models(tmp_path, monkeypatch, capsys):
    """Rebuilt from public functions; 40 places, where tolerance 0 scores 0.487, 1 scores 0.511."""
    from skdroso._bench import fly_models

    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--n-places", "40", "--n-estimators", "2", "--tolerance", "1", "-q"]) == 0
    table = _table(capsys.readouterr().out)
    data = make_traversals(40, tolerance=1, random_state=0)
    model = fly_models(n_estimators=2, random_state=0)["DrosoNet"]
    model.fit(data.X_reference, data.y_reference)
    y_pred, confidence = predict_with_confidence(model, data.X_query)
    expected = sequential_pr_auc(data.y_query, y_pred, confidence, tolerance=1, recall="matches")
    assert table["DrosoNet"] == (
        round(expected, 3), round(recall_at_1(data.y_query, y_pred, tolerance=1), 3)
    )
    assert set(table) == {"FlyNet", "DrosoNet", "Voting (2)", "Voting (2) + sequence"}


def test_sequence_length_in_train_predict_and_evaluate(traversal, tmp_path):
    from skdroso.io import load
    from skdroso.sequence import SequenceMatcher

    ref, query = traversal
    model = tmp_path / "model.skdroso"
    out = _run(
        "train", "--reference", ref, "--out", model, "--n-estimators", 2,
        "--sequence-length", 4, "-q",
    ).stdout
    assert "sequence (4 frames)" in out
    stored = load(model)
    assert isinstance(stored, SequenceMatcher) and stored.sequence_length == 4
    # predict uses the stored length; --sequence-length overrides it
    lines = _run("predict", "--model", model, query).stdout.splitlines()
    places = stored.predict(sorted(query.iterdir(), key=lambda p: int(p.stem[7:])))
    assert [int(line.split("\t")[1]) for line in lines] == list(places)
    one = _run("predict", "--model", model, "--sequence-length", 1, query).stdout
    assert [int(line.split("\t")[1]) for line in one.splitlines()] == list(
        stored.estimator_.predict(sorted(query.iterdir(), key=lambda p: int(p.stem[7:])))
    )
    err = _run("predict", "--model", model, "--sequence-length", 20, query, expect=2).stderr
    assert "shorter than sequence_length=20" in err
    out = _run(
        "evaluate", "--reference", ref, "--query", query, "--tolerance", 1,
        "--n-estimators", 2, "--sequence-length", 3, "--out-dir", tmp_path, "-q",
    ).stdout
    assert "| Voting (2) + sequence" in out and "last 3 frames" in out


def test_bench_quick():
    out = _run("bench", "--quick", "--n-places", 30, "--n-pixels", 256, "-q").stdout
    assert "ms/frame batched" in out and "paper MB" in out and "PR-AUC" in out
    assert "| Voting (8)" in out and "12.16" in out
    # the peers, measured in the same run, without paper figures
    for peer in ("1-NN cosine (numpy)", "sklearn 1-NN (brute)", "sklearn bagging (8)"):
        assert f"| {peer}" in out
    assert "scikit-learn's bagging of 8" in out
    out = _run("bench", "--quick", "--n-places", 30, "--n-pixels", 256, "--no-peers",
               "-q").stdout
    assert "| Voting (8)" in out and "bagging" not in out


def _problem_folders(root, traversal):
    """Folders for each error; ``abc`` and ``broken`` pair by name."""
    (root / "empty").mkdir()
    (root / "text").mkdir()
    (root / "text" / "notes.txt").write_text("no image here")
    three = make_traversals(3).X_reference
    abc = _write_images(root / "abc", three, ["a.png", "b.png", "c.png"])
    broken = _write_images(root / "broken", three[:2], ["a.png", "b.png"])
    (broken / "c.png").write_bytes(b"not a png")
    return {"ref": traversal[0], "abc": abc, "empty": root / "empty",
            "text": root / "text", "broken": broken, "missing": root / "missing"}


@pytest.mark.parametrize(
    "reference, query, message",
    [
        ("missing", "ref", "folder does not exist: '.*missing'"),
        ("ref", "empty", "folder is empty: '.*empty'"),
        ("text", "ref", "No file in '.*text' matches an image extension"),
        ("abc", "broken", "cannot be decoded by OpenCV: '.*c.png'"),
        ("ref", "abc", "cannot pair the query folder '.*abc'.*by index fails"),
    ],
)
def test_evaluate_errors(traversal, tmp_path, reference, query, message):
    folders = _problem_folders(tmp_path, traversal)
    stderr = _run(
        "evaluate", "--reference", folders[reference], "--query", folders[query],
        "--tolerance", 1, cwd=tmp_path, expect=2,
    ).stderr
    last = stderr.splitlines()[-1]
    assert last.startswith("skdroso: error: ") and re.search(message, last), stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (("demo", "--n-places", 0), "--n-places: must be at least 2, got 0"),
        (("bench", "--n-estimators", 0), "--n-estimators: must be at least 1, got 0"),
        (("predict", "--model", "nowhere.skdroso", "."),
         "model file not found or not a file: 'nowhere.skdroso'"),
    ],
)
def test_option_errors(tmp_path, args, message):
    stderr = _run(*args, cwd=tmp_path, expect=2).stderr
    assert message in stderr and "error:" in stderr
