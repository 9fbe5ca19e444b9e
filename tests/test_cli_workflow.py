"""The practitioner's workflow on the command line (issue 15).

Every example of ``skdroso --help`` and every command of
``docs/getting_started.rst`` runs here; ``train`` reproduces a tuned model;
``predict`` takes one image; ``evaluate --model`` warns about places the model
never learned; progress shows on a terminal and stays out of logs.
"""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from skdroso import VotingDrosoEnsemble
from skdroso import io as model_io
from skdroso._cli import _EPILOG, main
from skdroso.datasets import make_traversals

ROOT = Path(__file__).resolve().parents[1]
N_PLACES = 16


def _write_route(folder_ref, folder_query):
    data = make_traversals(N_PLACES, random_state=0)
    for folder, images in ((folder_ref, data.X_reference), (folder_query, data.X_query)):
        folder.mkdir(parents=True)
        for i, image in enumerate(images):
            cv2.imwrite(str(folder / f"frame{i}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))


@pytest.fixture
def in_route(tmp_path, monkeypatch):
    """A temporary working folder holding ref/ and query/ (16 places), and new_wing/."""
    _write_route(tmp_path / "ref", tmp_path / "query")
    data = make_traversals(4, random_state=1)
    (tmp_path / "new_wing").mkdir()
    for i, image in enumerate(data.X_reference):  # places after the route's last
        cv2.imwrite(str(tmp_path / "new_wing" / f"w{i}.png"),
                    cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _run_line(line, capsys):
    """Run one documented command line in this process; return its stdout."""
    words = shlex.split(line.split("#")[0])
    redirect = None
    if ">" in words:
        at = words.index(">")
        words, redirect = words[:at], words[at + 1]
    if words[:3] == ["python", "-m", "skdroso"]:
        words = words[3:]
    assert words[0] == "skdroso" or words[0] in (
        "demo", "evaluate", "train", "predict", "tune", "bench"
    ), line
    words = words[1:] if words[0] == "skdroso" else words
    status = main(words)
    out, err = capsys.readouterr()
    assert status == 0, (line, err)
    if redirect is not None:
        Path(redirect).write_text(out)
    return out


def _help_examples():
    lines = _EPILOG.split("examples:\n")[1].split("\n\n")[0].splitlines()
    return [line.strip() for line in lines if line.strip().startswith("skdroso ")]


def test_every_help_example_runs(in_route, capsys):
    examples = _help_examples()
    assert len(examples) >= 7
    outputs = {line: _run_line(line, capsys) for line in examples}
    assert "| Voting (64)" in outputs[examples[0]]  # the demo's table
    places = (in_route / "places.tsv").read_text().splitlines()
    assert len(places) == N_PLACES
    one = [out for line, out in outputs.items() if line.endswith("frame3.png")][0]
    assert one.split("\t")[0] == "frame3.png"
    # the partial model learned places 0 .. 49 of 16: all of them
    assert model_io.load(in_route / "part.skdroso")[-1].classes_.tolist() == list(
        range(N_PLACES)
    )


def test_getting_started_commands_run(tmp_path, monkeypatch, capsys):
    text = (ROOT / "docs" / "getting_started.rst").read_text()
    commands = re.findall(r"^ +(python -m skdroso .+)$", text, flags=re.MULTILINE)
    assert any(" evaluate " in c and "--tolerance" in c for c in commands)
    _write_route(tmp_path / "route" / "summer", tmp_path / "route" / "winter")
    monkeypatch.chdir(tmp_path)
    for command in commands:
        if command.endswith(" demo"):
            continue  # the demo runs in test_every_help_example_runs
        # the page's Nordland range and frame, on a 16-place route
        command = command.replace("1000:2000", "2:14").replace("frame1500", "frame5")
        _run_line(command + " --n-estimators 4" * (" evaluate " in command), capsys)
    assert (tmp_path / "route.skdroso").is_file()


def test_train_reproduces_a_tuned_model(in_route, capsys):
    """train's options give exactly the model of the same settings in Python."""
    main(["train", "--reference", "ref", "--out", "m.skdroso", "--n-estimators", "3",
          "--vote-range", "2", "--size", "16x8", "--patch-size", "4",
          "--places", "3:13", "--random-state", "5", "-q"])
    model = model_io.load(in_route / "m.skdroso")
    preprocessor, ensemble = model[0], model[-1]
    assert preprocessor.size == (16, 8) and preprocessor.patch_normalization == 4
    assert isinstance(ensemble, VotingDrosoEnsemble)
    assert (ensemble.n_estimators, ensemble.vote_range, ensemble.random_state) == (3, 2, 5)
    assert ensemble.verbose == 0  # the file keeps no terminal setting
    assert ensemble.classes_.tolist() == list(range(3, 13))  # positions in the route
    assert ensemble.n_features_in_ == 16 * 8
    capsys.readouterr()
    main(["train", "--reference", "ref", "--out", "n.skdroso", "--patch-size", "none",
          "--vote-range", "none", "--model", "drosonet", "--pattern", "frame1*", "-q"])
    model = model_io.load(in_route / "n.skdroso")
    assert model[0].patch_normalization is None
    # frame1, frame10 .. frame15 in natural order: places 0 .. 6 of that selection
    assert model[-1].classes_.tolist() == list(range(7))


@pytest.mark.parametrize("text, message", [
    (("--vote-range", "1.5"), "--vote-range: expected a number of places"),
    (("--size", "64"), "--size: expected WIDTHxHEIGHT"),
    (("--patch-size", "1"), "--patch-size: must be at least 2"),
    (("--places", "9:3"), "STOP must exceed START"),
])
def test_train_option_errors(in_route, capsys, text, message):
    with pytest.raises(SystemExit):
        main(["train", "--reference", "ref", "--out", "x.skdroso", *text])
    assert message in capsys.readouterr().err


def test_predict_one_image_file_equals_its_line_of_the_folder(in_route, capsys):
    main(["train", "--reference", "ref", "--out", "m.skdroso", "--n-estimators", "2",
          "-q"])
    capsys.readouterr()
    main(["predict", "--model", "m.skdroso", "query"])
    folder = {line.split("\t")[0]: line for line in capsys.readouterr().out.splitlines()}
    for name in ("frame0.png", "frame11.png"):
        main(["predict", "--model", "m.skdroso", f"query/{name}"])
        assert capsys.readouterr().out.strip() == folder[name]
    (in_route / "bad.png").write_bytes(b"not an image")
    assert main(["predict", "--model", "m.skdroso", "bad.png"]) == 2
    assert "cannot be decoded by OpenCV: 'bad.png'" in capsys.readouterr().err


def test_evaluate_warns_when_queries_are_outside_the_models_places(in_route, capsys):
    main(["train", "--reference", "ref", "--out", "m.skdroso", "--n-estimators", "2",
          "--places", "0:8", "-q"])
    capsys.readouterr()
    args = ["evaluate", "--reference", "ref", "--query", "query", "--tolerance", "1",
            "--model", "m.skdroso", "-q"]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "warning: 8 of 16 queries are of places outside the model's (8 places, 0 .. 7)" in err
    assert "--places START:STOP" in err
    assert main(args + ["--places", "0:8"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert main(args + ["--places", "0:8", "--vote-range", "3", "--size", "8x8"]) == 0
    assert "warning: --vote-range, --size ignored with --model" in capsys.readouterr().err


def test_evaluate_table_has_the_vpr_figures(in_route, capsys):
    from skdroso.metrics import recall_at_100_precision, recall_at_k

    main(["train", "--reference", "ref", "--out", "m.skdroso", "--n-estimators", "3",
          "-q"])
    capsys.readouterr()
    main(["evaluate", "--reference", "ref", "--query", "query", "--tolerance", "1",
          "--model", "m.skdroso", "-q"])
    out = capsys.readouterr().out
    header = [c.strip() for c in out.split("| method")[1].splitlines()[0].split("|")]
    row = [c.strip() for c in out.split("| Voting (3)")[1].splitlines()[0].split("|")]
    values = dict(zip(header[1:], row[1:]))
    model = model_io.load(in_route / "m.skdroso")
    images = [str(in_route / "query" / f"frame{i}.png") for i in range(N_PLACES)]
    scores = model.decision_function(images)
    y = np.arange(N_PLACES)
    assert values["recall@5"] == f"{recall_at_k(y, scores, k=5, tolerance=1):.3f}"
    assert values["recall@10"] == f"{recall_at_k(y, scores, k=10, tolerance=1):.3f}"
    expected = recall_at_100_precision(y, scores.argmax(axis=1), scores.max(axis=1),
                                       tolerance=1)
    assert values["R@100P"] == f"{expected:.3f}"


def test_tune_refits_on_the_chosen_figure_and_prints_its_train_command(in_route, capsys):
    status = main(["tune", "--reference", "ref", "--query", "query", "--tolerance", "1",
                   "--n-estimators", "2,4", "--vote-range", "0,none", "--refit",
                   "recall_at_100_precision", "--out", "best.skdroso", "-v"])
    out, err = capsys.readouterr()
    assert status == 0
    assert "skdroso: settings scored: 4/4" in err  # -v: progress in a log too
    rows = [line for line in out.splitlines() if re.match(r"\|\s+\d", line)]
    assert len(rows) == 4
    best_line = next(line for line in rows if line.rstrip("| ").endswith(" 1"))
    members, vote_range = (c.strip() for c in best_line.split("|")[1:3])
    assert f"best by recall_at_100_precision: {members} members, vote range {vote_range}" in out
    command = re.search(r"^  (skdroso train .+)$", out, flags=re.MULTILINE).group(1)
    saved = model_io.load(in_route / "best.skdroso")[-1]
    assert saved.n_estimators == int(members)
    assert str(saved.vote_range).lower() == vote_range
    assert saved.classes_.tolist() == list(range(N_PLACES))  # the reference only
    # the printed command fits the same model
    main(shlex.split(command.replace("MODEL", "again.skdroso"))[1:] + ["-q"])
    again = model_io.load(in_route / "again.skdroso")[-1]
    query = [str(in_route / "query" / f"frame{i}.png") for i in range(N_PLACES)]
    best = model_io.load(in_route / "best.skdroso")
    np.testing.assert_array_equal(
        best.decision_function(query),
        model_io.load(in_route / "again.skdroso").decision_function(query),
    )
    assert again.n_estimators == saved.n_estimators


def _cli(args, cwd):
    """Run the command line in a subprocess whose stderr is a pipe (not a terminal)."""
    return subprocess.run(
        [sys.executable, "-m", "skdroso", *args], cwd=cwd, capture_output=True,
        text=True, timeout=120,
    )


def test_progress_stays_out_of_logs_unless_asked(in_route):
    args = ["train", "--reference", "ref", "--out", "m.skdroso", "--n-estimators", "4"]
    quiet_log = _cli(args, in_route).stderr
    assert "members fitted" not in quiet_log and "\r" not in quiet_log
    verbose_log = _cli(args + ["-v"], in_route).stderr
    assert "VotingDrosoEnsemble: members fitted: 4/4" in verbose_log
    assert "\r" not in verbose_log


def test_progress_is_on_by_default_on_a_terminal(in_route, monkeypatch, capsys):
    monkeypatch.setattr("skdroso._cli.common.is_terminal", lambda stream: True)
    main(["train", "--reference", "ref", "--out", "m.skdroso", "--n-estimators", "3"])
    assert "members fitted" in capsys.readouterr().err
    main(["train", "--reference", "ref", "--out", "m.skdroso", "--n-estimators", "3",
          "-q"])
    assert capsys.readouterr().err == ""
