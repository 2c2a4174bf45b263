"""The one compiled module; everything else is declared in pyproject.toml.

The wall and stress loops of the rheology are compiled when the package is
installed, so a run loads them as a shared library in about a millisecond
(a just-in-time compiler took 0.6-0.7 s to import and load them per process).
"""
from setuptools import Extension, setup

setup(ext_modules=[Extension("problems.granular.model._kernels",
                             ["problems/granular/model/_kernels.pyx"])])
