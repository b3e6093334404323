"""The version of pzc, in one place: ``pzc.__version__``, ``pzc --version`` and the
distribution's metadata (pyproject.toml reads it) all take it from here."""
VERSION = "0.1.0"
