"""Build the optional compiled kernels; everything else is in pyproject.toml.

Without a C compiler the build skips ``skdroso._core._ckernels`` (``optional=True``)
and skdroso runs the same computations in numpy and scipy, with the same
results; see skdroso/_core/kernels.py.
"""

import os

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class BuildKernels(build_ext):
    """``-ffp-contract=off`` for GCC and clang: ``a * b + c`` rounds twice, as in numpy.

    Without it GCC fuses a multiplication and an addition into one FMA (one
    rounding) wherever the target has FMA, and the kernels' scaled logits
    would differ from numpy's in the last bit. MSVC does not contract by
    default. ``-fno-math-errno`` lets ``sqrtf`` (Adam's step) be one vector
    instruction: the kernels never read ``errno``, and the square root stays
    correctly rounded. ``-pthread`` (POSIX systems) links the thread library
    that the kernels' helper thread uses, also where the C library does not
    hold it (glibc before 2.34).
    """

    def build_extensions(self):
        if self.compiler.compiler_type != "msvc":
            for extension in self.extensions:
                extension.extra_compile_args += ["-ffp-contract=off", "-fno-math-errno"]
                if os.name == "posix":
                    # the helper thread of one frame's vote (frame_vote_pair)
                    extension.extra_compile_args.append("-pthread")
                    extension.extra_link_args.append("-pthread")
        super().build_extensions()


setup(
    ext_modules=[
        Extension("skdroso._core._ckernels", sources=["skdroso/_core/_ckernels.c"], optional=True)
    ],
    cmdclass={"build_ext": BuildKernels},
)
