"""pastel_core: the pure, typed library behind the pastel pipeline.

It never imports Prefect (``tests/test_layers.py`` enforces it); orchestration
lives in ``tasks/`` and ``flows/``. See ``pastel_core/README.md`` for the layers.
"""

__version__ = "0.1.0"
