"""``make bench``: speed figures, the median of repeated runs, each beside a baseline measured in
the same run. ``python -m bench [SECTION ...]``; a section is a module here with ``rows()``."""
