"""reproduce-tables: the run matrix of the thesis' results tables, their layouts, the
thesis' numbers (``paper/``), the trend check and the figures."""
