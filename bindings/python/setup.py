"""The bh07 Python package: `pip install bindings/python` (offline: no dependency is fetched;
numpy comes from Debian's python3-numpy). It is pure Python over the C library, which it finds
from $BH07_LIBRARY, from where `cmake --install` put it, or on the loader path."""
from setuptools import setup

setup(
    name="bh07",
    version="0.1.0",
    description="Being-H0.7 runtime: the bh07 C library from Python (ctypes, numpy)",
    packages=["bh07"],
    package_data={"bh07": ["py.typed"]},
    python_requires=">=3.9",
    install_requires=["numpy"],
)
