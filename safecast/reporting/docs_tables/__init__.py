"""The results tables of the README and ``docs/``, regenerated from committed records: the
engine that finds and rewrites the marked tables (``engine``) and the kinds that only the docs
show — the paper's claims judged (``claims``), one option's variant (``variants``), the paper
beside this project (``paper_vs_here``) and the test suite's runs (``suite_runs``)."""
