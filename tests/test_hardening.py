"""The defects of the red-team pass (issue 14), one test per item.

Each test failed before the fix: the item number of the issue is in its name.
Model files are crafted the way an attacker would: a fitted model whose
attributes are changed before :func:`skdroso.io.save` (so its checksums are
valid), or a header edited and re-packed with ``io._pack``.
"""

import json
import os
import re
import subprocess
import sys
import threading
import tracemalloc
import warnings

import joblib
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sklearn.pipeline import make_pipeline
from sklearn.utils._param_validation import InvalidParameterError
from threadpoolctl import threadpool_info, threadpool_limits

from skdroso import DrosoNetClassifier, FlyNetClassifier, VotingDrosoEnsemble, io
from skdroso import _cli
from skdroso._core import kernels
from skdroso.exceptions import InconsistentVersionWarning, ModelFileError
from skdroso.preprocessing import ImagePreprocessor


def small_ensemble(**params):
    params = {
        "estimator": DrosoNetClassifier(n_neurons=16, max_iter=2),
        "n_estimators": 2,
        "random_state": 0,
        **params,
    }
    return VotingDrosoEnsemble(**params)


@pytest.fixture(scope="module")
def models(route):
    X, y, _ = route
    return {
        "drosonet": DrosoNetClassifier(n_neurons=32, max_iter=5, random_state=0).fit(X, y),
        "flynet": FlyNetClassifier(max_iter=5, random_state=0).fit(X, y),
        "ensemble": small_ensemble().fit(X, y),
    }


def resaved(model, tmp_path, change):
    """``model`` with ``change`` applied to a copy, saved: a file with valid checksums."""
    copy = joblib.load(_dump(model, tmp_path))
    change(copy)
    path = tmp_path / "crafted.skdroso"
    io.save(copy, path)
    return path


def _dump(model, tmp_path):
    path = tmp_path / "copy.joblib"
    joblib.dump(model, path)
    return path


def split_model_file(content):
    length = int.from_bytes(content[12:20], "little")
    return json.loads(content[52 : 52 + length]), content[52 + length :]


def repacked(path, edit):
    """The file at ``path`` with its header edited by ``edit``, checksums recomputed."""
    header, payload = split_model_file(path.read_bytes())
    header.pop("payload")
    edit(header)
    path.write_bytes(b"".join(io._pack(header, payload)))
    return path


# --- 1. python -OO ----------------------------------------------------------------


def test_1_import_and_cli_work_under_python_OO(tmp_path):
    code = (
        "import skdroso, skdroso.io, skdroso.metrics, skdroso.model_selection,"
        " skdroso.datasets, skdroso.preprocessing, skdroso._cli;"
        " assert skdroso.VotingDrosoEnsemble.__doc__ is None;"
        " skdroso._cli.main(['--help'])"
    )
    result = subprocess.run(
        [sys.executable, "-OO", "-c", code], capture_output=True, text=True,
        cwd=tmp_path, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "usage: skdroso" in result.stdout


# --- 2. machine-local settings do not travel ----------------------------------------


def test_2_model_file_carries_no_cache_folder_nor_jobs(route, tmp_path):
    X, y, _ = route
    cache = tmp_path / "cache"
    model = make_pipeline(
        ImagePreprocessor(size=(16, 8)),
        small_ensemble(memory=joblib.Memory(cache, verbose=0)),
    )
    images = X.reshape(-1, 16, 8)[..., np.newaxis]
    model.fit(images, y).set_params(votingdrosoensemble__n_jobs=2, votingdrosoensemble__verbose=3)
    path = tmp_path / "m.skdroso"
    io.save(model, path)
    assert str(cache).encode() not in path.read_bytes()
    loaded = io.load(path)
    ensemble = loaded[-1]
    assert (ensemble.memory, ensemble.n_jobs, ensemble.verbose) == (None, None, 0)
    assert loaded.memory is None

    # a file written by an older save, or crafted, that names a cache folder
    def point_at_cache(header):
        params = header["model"]["params"]["steps"][1]["__tuple__"][1]["params"]
        params.update(memory=str(cache), n_jobs=200, verbose=5)
        header["model"]["params"]["memory"] = str(cache)

    loaded = io.load(repacked(path, point_at_cache))
    assert (loaded[-1].memory, loaded[-1].n_jobs, loaded[-1].verbose) == (None, None, 0)
    assert loaded.memory is None
    np.testing.assert_array_equal(loaded.predict(images), model.predict(images))


# --- 3. overlapping predicts and the process's BLAS threads ------------------------


def _blas_threads():
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


def test_3_overlapping_predicts_leave_the_blas_threads_as_they_were(route):
    """A enters, B enters, A leaves, B leaves: the order that broke threadpool_limits."""
    X, y, query = route
    # FlyNet members: float layers, whose scores multiply through BLAS
    # (compiled int8 members call no BLAS and set no limit: the next test)
    flynet = FlyNetClassifier(max_iter=2)
    first = small_ensemble(estimator=flynet).fit(X, y)
    second = small_ensemble(estimator=flynet).fit(X, y)
    assert not first._stack().blas_free
    batch = np.tile(query, (8, 1))  # 320 rows: two chunks, the multi-chunk path
    expected = second.predict(batch)
    before = _blas_threads()
    if not before or max(before) < 2:
        pytest.skip("BLAS runs one thread here: no limit to leave behind")
    first_inside, second_inside, first_done = (threading.Event() for _ in range(3))
    results, seen = {}, {}

    def pause(ensemble, name, arrived, wait_for):
        vote_rows = ensemble._vote_rows

        def paused(rows):
            arrived.set()
            assert wait_for.wait(30), "the other thread never arrived"
            seen.setdefault(name, _blas_threads())
            return vote_rows(rows)

        ensemble._vote_rows = paused

    pause(first, "first", first_inside, second_inside)
    pause(second, "second", second_inside, first_done)

    def run(name, model, done=None):
        results[name] = model.predict(batch)
        if done is not None:
            done.set()

    threads = [threading.Thread(target=run, args=("first", first, first_done)),
               threading.Thread(target=run, args=("second", second))]
    threads[0].start()
    assert first_inside.wait(30)
    threads[1].start()
    for thread in threads:
        thread.join(60)
    after = _blas_threads()
    if after != before:  # do not leave the rest of the session on one thread
        threading.Thread(target=lambda: threadpool_limits(limits=max(before))).start()
    assert after == before
    # the second predict still ran on one BLAS thread after the first had left
    assert set(seen["first"]) == set(seen["second"]) == {1}
    np.testing.assert_array_equal(results["first"], expected)
    np.testing.assert_array_equal(results["second"], expected)


def test_3_predicts_of_blas_free_members_set_no_blas_limit(route, monkeypatch):
    # compiled int8 members (the kernels: no BLAS call) skip the limit, whose
    # setting and restoring cost milliseconds a predict; the numpy
    # references multiply through BLAS and keep it, with the same answers
    import skdroso._ensemble as ensemble_module

    X, y, query = route
    batch = np.tile(query, (8, 1))  # 320 rows: two chunks, the multi-chunk path
    model = small_ensemble(n_jobs=2).fit(X, y)
    limits = []
    limit = ensemble_module.one_blas_thread

    def counted():
        limits.append(1)
        return limit()

    monkeypatch.setattr(ensemble_module, "one_blas_thread", counted)
    expected = model.predict(batch)
    if kernels.compiled():
        assert model._stack().blas_free and limits == []
    with kernels.backend("numpy"):
        reference = small_ensemble(n_jobs=2).fit(X, y)
        np.testing.assert_array_equal(reference.predict(batch), expected)
        assert not reference._stack().blas_free
    assert limits == [1]


# --- 5. fitted state: on fit, and on load -------------------------------------------


@pytest.mark.parametrize("make", [
    lambda: FlyNetClassifier(learning_rate=1e38, max_iter=5, random_state=0),
    lambda: DrosoNetClassifier(n_neurons=32, learning_rate=1e38, max_iter=5, random_state=0),
    lambda: small_ensemble(estimator=FlyNetClassifier(learning_rate=1e38, max_iter=5)),
], ids=["flynet", "drosonet", "ensemble"])
def test_5_a_diverged_fit_raises_and_leaves_nothing_fitted(route, make):
    X, y, _ = route
    model = make()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no numpy noise either
        with pytest.raises(ValueError, match="The training diverged.*Lower learning_rate"):
            model.fit(X, y)
    assert not hasattr(model, "classes_")


def _set(**attributes):
    def change(model):
        for name, value in attributes.items():
            setattr(model, name, value)

    return change


def _set_member(k, **attributes):
    def change(ensemble):
        for name, value in attributes.items():
            setattr(ensemble.estimators_[k], name, value)

    return change


def _replace_member(k, member):
    def change(ensemble):
        ensemble.estimators_[k] = member

    return change


NO_FIT = "no fit produces: "
CRAFTED_STATES = [
    ("drosonet", _set(weight_scale_=np.full((), np.nan, np.float32)),
     NO_FIT + "weight_scale_ holds NaN"),
    ("drosonet", _set(n_active_=33), NO_FIT + "n_active_=33 but n_neurons and binarize_ratio give 16"),
    ("drosonet", _set(n_neurons=10**7), NO_FIT + "n_active_=16 but .* give 5000000"),
    ("drosonet", _set(n_neurons=10**7, binarize_ratio=16 / 10**7),
     NO_FIT + r"weights_ has shape \(32, 40\).*\(10000000, 40\)"),
    ("drosonet", _set(intercept_=np.full(40, np.inf, np.float32)), NO_FIT + "intercept_ holds NaN or inf"),
    ("drosonet", _set(weights_=np.zeros((32, 40), np.float32)),
     NO_FIT + "weights_ has dtype float32, not int8"),
    ("drosonet", _set(classes_=np.arange(40)[::-1].copy()), NO_FIT + "classes_ is not sorted"),
    ("drosonet", _set(projection_seed_=-1), NO_FIT + "projection_seed_=-1 is outside"),
    ("drosonet", _set(n_features_in_=10**12), NO_FIT + "n_features_in_=1000000000000 is outside"),
    ("drosonet", _set(n_features_in_=2**24, sampling_ratio=1.0, n_connections_=2**24),
     NO_FIT + "its projection would hold 536870912 pixel indices"),
    ("drosonet", _set(sampling_ratio=5.0), "invalid parameter.*'sampling_ratio' parameter"),
    ("flynet", _set(weights_=np.full((64, 40), np.nan, np.float32)), NO_FIT + "weights_ holds NaN"),
    ("flynet", _set(loss_=float("nan")), NO_FIT + "loss_=nan is not a finite number"),
    ("ensemble", _set(vote_range_=2**62), NO_FIT + "vote_range_=4611686018427387904 but vote_range"),
    ("ensemble", _set(estimators_=[]), NO_FIT + "estimators_ does not hold n_estimators=2 members"),
    ("ensemble", _replace_member(0, ImagePreprocessor().fit()), NO_FIT + "member 0 is a ImagePreprocessor"),
    ("ensemble", _set_member(1, classes_=np.arange(1, 41)), NO_FIT + "member 1 has other classes_"),
    ("ensemble", _set(n_jobs=0), None),  # machine-local: reset, so this one loads
]


@pytest.mark.parametrize("name, change, match", CRAFTED_STATES)
def test_5_load_refuses_a_state_no_fit_produces(models, route, tmp_path, name, change, match):
    path = resaved(models[name], tmp_path, change)
    tracemalloc.start()
    try:
        if match is None:
            io.load(path).predict(route[2])
            return
        with pytest.raises(ModelFileError, match=match):
            io.load(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20 * 2**20  # refused before anything is built from the sizes


@pytest.mark.parametrize("size, match", [
    ((8, 8), "takes 128 features but the step before gives 64"),
    # rows of 2**25 pixels: the first prediction would allocate 128 MiB an image
    ((8192, 4096), "gives rows of 33554432 pixels, more than the 16777216"),
])
@pytest.mark.parametrize("fitted", [True, False])  # it learns nothing: unfitted works too
def test_5_load_refuses_a_pipeline_that_cannot_predict(models, tmp_path, size, match, fitted):
    preprocessor = ImagePreprocessor(size=size)
    pipeline = make_pipeline(preprocessor.fit() if fitted else preprocessor, models["drosonet"])
    path = tmp_path / "p.skdroso"
    io.save(pipeline, path)
    with pytest.raises(ModelFileError, match=match):
        io.load(path)


def _estimator_nodes(node):
    if isinstance(node, dict):
        if "__estimator__" in node:
            yield node
        for value in node.values():
            yield from _estimator_nodes(value)
    elif isinstance(node, list):
        for value in node:
            yield from _estimator_nodes(value)


_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**64), 2**64), st.floats(),
    st.text(max_size=4), st.lists(st.integers(-3, 3), max_size=3),
    st.integers(0, 12).map(lambda k: {"__array__": k}),
)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_5_any_stored_value_gives_a_working_model_or_a_model_file_error(
    models, route, tmp_path, data
):
    """Valid checksums, one parameter or fitted value replaced by anything JSON holds."""
    name = data.draw(st.sampled_from(sorted(models)))
    path = tmp_path / f"{name}.skdroso"
    if not path.exists():
        io.save(models[name], path)
    header, payload = split_model_file(path.read_bytes())
    header.pop("payload")
    nodes = list(_estimator_nodes(header["model"]))
    node = data.draw(st.sampled_from(nodes))
    part = data.draw(st.sampled_from(["params", "fitted"]))
    if not node[part]:
        return
    key = data.draw(st.sampled_from(sorted(node[part])))
    node[part][key] = data.draw(_VALUES)
    crafted = tmp_path / "crafted.skdroso"
    crafted.write_bytes(b"".join(io._pack(header, payload)))
    try:
        model = io.load(crafted)
    except ModelFileError:
        return
    try:  # a model that loads predicts, or says the query does not fit it
        assert model.predict(route[2]).shape == (len(route[2]),)
    except ValueError as exc:
        assert re.search(r"X has 128 features, but \w+ is expecting \d+ features", str(exc))


# --- 6. declared sizes first, bounded header parser --------------------------------


def _peak_of_refused_load(path, match):
    tracemalloc.start()
    try:
        with pytest.raises(ModelFileError, match=match):
            io.load(path)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_6_a_huge_sparse_file_is_refused_without_reading_it(models, tmp_path):
    path = tmp_path / "sparse.skdroso"
    io.save(models["drosonet"], path)
    os.truncate(path, path.stat().st_size + 256 * 2**20)  # a hole: costs no disk
    peak = _peak_of_refused_load(path, "268435456 unexpected bytes follow")
    assert peak < 4 * 2**20


def test_6_a_header_of_many_empty_lists_is_refused_before_parsing(models, tmp_path):
    path = tmp_path / "lists.skdroso"
    io.save(models["drosonet"], path)
    repacked(path, lambda header: header.update(model=[[]] * 2**20))
    header_bytes = int.from_bytes(path.read_bytes()[12:20], "little")
    peak = _peak_of_refused_load(path, "header of more than 1048576 entries")
    assert peak < 3 * header_bytes  # parsing it would take about 30 times its size


def test_6_12_garbage_after_the_magic_is_corruption_not_a_newer_format(tmp_path):
    path = tmp_path / "garbage"
    path.write_bytes(io.MAGIC + bytes(range(200, 256)) * 3)
    with pytest.raises(ModelFileError, match="corrupted: its magic is followed") as info:
        io.load(path)
    assert "upgrade" not in str(info.value)


# --- 7. the vote's window clamp -----------------------------------------------------


@pytest.mark.parametrize("r", [2**62, 2**63 - 1])
def test_7_a_huge_vote_range_is_the_whole_route_on_both_paths(r):
    scores = np.random.RandomState(0).rand(9, 3, 7).astype(np.float32)
    whole = kernels._range_vote_numpy(scores, 7, False)  # windows in blocks of 8 members
    np.testing.assert_array_equal(kernels._range_vote_numpy(scores, r, False), whole)
    np.testing.assert_array_equal(kernels.range_vote(scores, r), kernels.range_vote(scores, 7))
    if kernels.available():  # the C loop clamps too, called directly
        # every member into one block: the unbounded vote's member-by-member sum
        block = np.zeros((3, 7), np.float32)
        kernels._ckernels.vote_members(scores, 9, 3, 7, r, block)
        np.testing.assert_array_equal(block, kernels._range_vote_numpy(scores, 7, True))


# --- 8. sample_weight scale ---------------------------------------------------------


@pytest.mark.parametrize("cls", [DrosoNetClassifier, FlyNetClassifier])
@pytest.mark.parametrize("scale", [1e-9, 1e22])
def test_8_uniform_sample_weight_of_any_scale_is_no_weight(route, cls, scale):
    X, y, query = route
    plain = cls(max_iter=20, random_state=0).fit(X, y)
    weighted = cls(max_iter=20, random_state=0).fit(X, y, sample_weight=np.full(len(y), scale))
    np.testing.assert_array_equal(weighted.predict(query), plain.predict(query))
    np.testing.assert_allclose(weighted.predict_proba(query), plain.predict_proba(query), rtol=1e-5)
    assert weighted.loss_ == pytest.approx(plain.loss_, rel=1e-5)
    assert weighted.loss_ < np.log(len(y))  # a mean cross-entropy, not weighted units


# --- 9. one colour frame --------------------------------------------------------------


def test_9_one_colour_frame_is_refused_as_ambiguous(route):
    X, y, _ = route
    frames = np.random.RandomState(0).randint(0, 256, (len(y), 24, 32, 3)).astype(np.uint8)
    model = make_pipeline(ImagePreprocessor(size=(16, 8)), DrosoNetClassifier(
        n_neurons=32, max_iter=5, random_state=0)).fit(list(frames), y)
    with pytest.raises(ValueError, match=r"shape \(24, 32, 3\), which is ambiguous.*\[frame\]"):
        model.predict(frames[7])
    assert model.predict([frames[7]]).shape == (1,)
    np.testing.assert_array_equal(model.predict(frames[7][np.newaxis]), model.predict([frames[7]]))


# --- 10. memory with random_state=None ---------------------------------------------


def test_10_a_cache_that_can_never_be_reused_warns(route, tmp_path):
    X, y, _ = route
    model = small_ensemble(memory=str(tmp_path / "cache")).set_params(random_state=None)
    with pytest.warns(UserWarning, match="random_state=None.*Set random_state to an int"):
        model.fit(X, y)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        small_ensemble(memory=str(tmp_path / "cache")).fit(X, y)
        small_ensemble().set_params(random_state=None).fit(X, y)


# --- 11. destinations are checked before the work ---------------------------------


def test_11_save_names_the_users_path(models, tmp_path):
    model = models["drosonet"]
    with pytest.raises(ValueError, match="path is empty"):
        io.save(model, "")
    with pytest.raises(IsADirectoryError, match=f"'{tmp_path}' names a folder"):
        io.save(model, tmp_path)
    with pytest.raises(FileNotFoundError, match="folder '.*missing' does not exist"):
        io.save(model, tmp_path / "missing" / "m.skdroso")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("args, message", [
    (["train", "--reference", "ref", "--out", "missing/m.sk"],
     "Cannot write the model file 'missing/m.sk': its folder 'missing' does not exist"),
    (["train", "--reference", "ref", "--out", "."], "'.' names a folder, not a model file"),
    (["evaluate", "--reference", "ref", "--query", "ref", "--tolerance", "1",
      "--out-dir", "a-file"], "--out-dir is not a folder: 'a-file'"),
    (["demo", "--out-dir", "a-file"], "--out-dir is not a folder: 'a-file'"),
])
def test_11_cli_checks_the_destination_before_the_work(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-file").write_text("not a folder")

    def no_work(*args, **kwargs):
        raise AssertionError("the work started before the destination was checked")

    for name in ("load_traversal", "load_traversal_pair", "make_traversals", "evaluate_models"):
        for module in (_cli.common, _cli.evaluate, _cli.train, _cli.predict, _cli.tune):
            if hasattr(module, name):
                monkeypatch.setattr(module, name, no_work)
    assert _cli.main(args) == 2
    stderr = capsys.readouterr().err
    assert message in stderr and ".tmp" not in stderr
    assert sorted(os.listdir(tmp_path)) == ["a-file"]


# --- 12. cosmetic --------------------------------------------------------------------


def test_12_loading_another_version_does_not_speak_of_unpickling(models, tmp_path):
    path = tmp_path / "m.skdroso"
    io.save(models["drosonet"], path)
    repacked(path, lambda header: header.update(skdroso_version="0.0.1"))
    with pytest.warns(InconsistentVersionWarning, match="saved by skdroso version 0.0.1") as info:
        io.load(path)
    assert "unpickle" not in str(info[0].message)


def test_12_zero_jobs_fail_validation(route):
    X, y, _ = route
    with pytest.raises(InvalidParameterError, match="'n_jobs' parameter"):
        small_ensemble(n_jobs=0).fit(X, y)
    small_ensemble(n_jobs=-1).fit(X, y)



@pytest.mark.parametrize("change, match", [
    # the file must not choose which method of the base model runs
    (_set(response_method_="partial_fit"), "response_method_='partial_fit' is not"),
    (_set(classes_=np.arange(100)), "classes_ are not its base model's classes_"),
])
def test_5_load_refuses_a_sequence_matcher_no_fit_produces(models, route, tmp_path, change, match):
    from sklearn.frozen import FrozenEstimator

    from skdroso.sequence import SequenceMatcher

    X, y, _ = route
    matcher = SequenceMatcher(FrozenEstimator(models["drosonet"]), sequence_length=2).fit(X, y)
    io.load(resaved(matcher, tmp_path, lambda m: None)).predict(route[2])  # untouched: loads
    with pytest.raises(ModelFileError, match=match):
        io.load(resaved(matcher, tmp_path, change))
