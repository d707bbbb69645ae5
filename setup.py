"""The optional C extension (everything else is in pyproject.toml).

``amateur_drawings.animate._native`` holds the animation's per-frame inner loops (mesh rasterising, GIF LZW) and
``amateur_drawings.animate._solve`` ARAP's linear algebra (envelope Cholesky, sparse products). They are
optional: where no C compiler is found the install goes on without it and the package uses its numpy + OpenCV
renderer, ffmpeg's GIF encoder and SciPy instead (``amateur_drawings/animate/native.py``).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "amateur_drawings.animate._native",
            sources=["amateur_drawings/animate/_native.c"],
            depends=["amateur_drawings/animate/_native_gif.c", "amateur_drawings/animate/_buffer.h"],  # included
            # -O3: 4-10% faster renders than -O2 in alternating A/B runs. No fused multiply-adds and no fast-math: the float32 steps must round as numpy's do.
            extra_compile_args=["-O3", "-ffp-contract=off", "-fno-fast-math", "-fno-math-errno"],
            optional=True,
        ),
        Extension(
            "amateur_drawings.animate._solve",
            sources=["amateur_drawings/animate/_solve.c"],
            depends=["amateur_drawings/animate/_buffer.h"],
            extra_compile_args=["-O3", "-ffp-contract=off", "-fno-fast-math", "-fno-math-errno"],
            optional=True,
        ),
    ]
)
