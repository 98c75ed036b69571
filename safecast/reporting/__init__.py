"""Reports: results tables, figures, the HTML run report, matrix tables and the matrix records
they read."""
