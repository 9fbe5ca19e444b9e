"""Which exceptions the command line reports as the user's errors, and which as bugs."""

import numpy as np
import pytest

from skdroso import DrosoNetClassifier
from skdroso._cli import CommandError, is_user_error, main
from skdroso._cli import evaluate as evaluate_command
from skdroso.io import load


def _caught(function, *args):
    try:
        function(*args)
    except Exception as exc:  # noqa: BLE001 - the test looks at whatever it raised
        return exc
    raise AssertionError("expected an exception")


def _numpy_bug():
    return np.zeros(3) + np.zeros(4)  # ValueError from inside numpy: a bug


def _library_os_error():
    raise OSError("a library's own failure, about no path")


def test_validation_errors_and_path_errors_are_the_users():
    X = np.random.RandomState(0).rand(4, 16)
    assert is_user_error(CommandError("no such place"))
    # skdroso's own checks
    assert is_user_error(_caught(DrosoNetClassifier().fit, X, np.zeros(4)))  # one class
    # scikit-learn's parameter and data checks, called by the estimators
    assert is_user_error(_caught(DrosoNetClassifier(n_neurons=0).fit, X, np.arange(4)))
    assert is_user_error(_caught(DrosoNetClassifier().fit, X[:, :, None], np.arange(4)))
    # the operating system's errors name their path; skdroso's name the user's file
    assert is_user_error(_caught(open, "/no/such/folder/file"))
    assert is_user_error(_caught(load, "/no/such/model.skdroso"))


def test_other_exceptions_are_bugs():
    assert not is_user_error(_caught(_numpy_bug))
    assert not is_user_error(_caught(_library_os_error))
    assert not is_user_error(_caught(lambda: {}["key"]))
    assert not is_user_error(ValueError("never raised, so from nowhere"))


def test_a_user_error_prints_one_line_and_exits_2(tmp_path, capsys):
    (tmp_path / "ref").mkdir()
    status = main(["evaluate", "--reference", str(tmp_path / "ref"), "--query",
                   str(tmp_path / "ref"), "--tolerance", "1", "--out-dir", str(tmp_path)])
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith("skdroso: error: ") and "empty" in err
    assert "Traceback" not in err


def test_a_bug_keeps_its_traceback(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(evaluate_command, "make_traversals", lambda *a, **k: _numpy_bug())
    with pytest.raises(ValueError, match="broadcast"):
        main(["demo", "--n-places", "10", "--out-dir", str(tmp_path), "-q"])
    assert "skdroso: error" not in capsys.readouterr().err


def _blas_threads():
    from threadpoolctl import threadpool_info

    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


def test_commands_run_with_one_blas_thread_and_restore_it(tmp_path, monkeypatch):
    before = _blas_threads()
    if not before or max(before) == 1:
        pytest.skip("BLAS runs one thread here already: nothing to limit")
    seen = []

    def record_and_stop(*args, **kwargs):
        seen.append(_blas_threads())
        raise CommandError("stopped by the test")

    monkeypatch.setattr(evaluate_command, "make_traversals", record_and_stop)
    assert main(["demo", "--n-places", "10", "--out-dir", str(tmp_path), "-q"]) == 2
    assert seen and all(n == 1 for n in seen[0])
    assert _blas_threads() == before


def _fit_in_worker_processes(estimator, X, y):
    from joblib import Parallel, delayed

    Parallel(n_jobs=2, backend="loky")(delayed(estimator.fit)(X, y) for _ in range(2))


def _numpy_bug_in_worker_processes():
    from joblib import Parallel, delayed

    Parallel(n_jobs=2, backend="loky")(delayed(_numpy_bug)() for _ in range(2))


def test_errors_raised_in_worker_processes_are_judged_by_the_workers_frame():
    # joblib raises a worker's exception again in the parent, from its own
    # frame; the worker's traceback is text in __cause__, and its innermost
    # frame decides, as it does for an exception raised here
    X = np.random.RandomState(0).rand(4, 16)
    assert is_user_error(
        _caught(_fit_in_worker_processes, DrosoNetClassifier(n_neurons=0), X, np.arange(4))
    )
    assert is_user_error(_caught(_fit_in_worker_processes, DrosoNetClassifier(), X, np.zeros(4)))
    assert not is_user_error(_caught(_numpy_bug_in_worker_processes))


def test_module_of_a_path_takes_the_last_package_folder():
    from skdroso._cli.main import _module_of

    venv = "/home/me/skdroso/.venv/lib/python3.11/site-packages"
    assert _module_of(f"{venv}/sklearn/utils/validation.py") == "sklearn.utils.validation"
    assert _module_of("/home/me/skdroso/skdroso/_cli/main.py") == "skdroso._cli.main"
    assert _module_of("/home/me/skdroso/skdroso/__init__.py") == "skdroso"
    assert _module_of(f"{venv}/numpy/_core/numeric.py") == ""
