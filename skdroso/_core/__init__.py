"""skdroso's numeric core: the fly models' arithmetic, without estimators.

Everything here works on plain arrays; nothing imports an estimator, a
dataset or scikit-learn's estimator machinery, and the estimators above
(``skdroso._classifier``, ``_ensemble``, ``_region``) are its only clients
besides the sequence matcher's softmax. Modules, bottom up:

- :mod:`~skdroso._core.blas`: one BLAS thread while skdroso works;
- :mod:`~skdroso._core.softmax`: the row-wise softmax, in place;
- :mod:`~skdroso._core.kernels`: every hot loop, one name per operation, the
  numpy reference and the compiled loop (``_ckernels.c``) side by side; the
  only module that chooses which runs;
- :mod:`~skdroso._core.encoding`: the fly projection's pixels and codes;
- :mod:`~skdroso._core.quantize`: int8 weights and their scale;
- :mod:`~skdroso._core.vote`: the range vote and its multi-candidate form;
- :mod:`~skdroso._core.training`: the softmax layer's Adam trainer;
- :mod:`~skdroso._core.stack`: stacked inference of many members at once.
"""
