"""The ``pbrl`` commands: one Hydra app per command over the packaged configs (``pbrl/configs``).

Each module (``train``, ``eval``, ``record``, ``infer``, ``serve``, ``render_house``, ``demo``) is a
thin layer: it checks the composed config, turns it into plain dicts, calls the library
(:mod:`pbrl.training`, :mod:`pbrl.evaluation`, :mod:`pbrl.data`, :mod:`pbrl.preferences`,
:mod:`pbrl.serve`) and prints or writes the result. Being Hydra apps, they take ``-m`` (multirun),
``--cfg job`` and ``--help``, and each run has a Hydra output dir. The library never imports this
package (``tests/test_layering.py``); :mod:`pbrl.cli` dispatches ``pbrl <command>`` here.
"""
