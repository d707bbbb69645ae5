"""Small helpers every package uses: the one atomic-write helper (``fileio``), the one progress helper of long jobs
(``progress``) and names imported on first use (``lazy_exports``)."""
