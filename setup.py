"""Build the optional compiled kernels; everything else is in pyproject.toml.

Without a C compiler the build skips ``skdroso._ckernels`` (``optional=True``)
and skdroso runs the same computations in numpy and scipy, with the same
results; see skdroso/_core/kernels.py.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension("skdroso._core._ckernels", sources=["skdroso/_core/_ckernels.c"], optional=True)
    ]
)
