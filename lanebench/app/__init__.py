"""The application layer: what the CLI shows people, built on the library below it.

* :mod:`lanebench.app.demo` -- ``lanebench demo``: synthetic data -> cache -> training -> prediction -> scores;
* :mod:`lanebench.app.tables` -- paper-style result tables (Markdown, CSV, LaTeX);
* :mod:`lanebench.app.pictures` -- lanes coloured by match, LaneAF's fields, contact sheets.

Nothing in the library (``lanebench`` core, converters, evaluators, baselines) imports this package.
"""
