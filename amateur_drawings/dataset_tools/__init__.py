"""Tools over a whole annotation file (the ``data`` subcommand's jobs): the paper's splits as manifests (``splits``),
statistics (``stats``), proportions compared between two files (``proportions``), character folders as one COCO
file (``character_coco``), the clean-pool review (``clean_pool``) and the quickstart's data steps (``quickstart``)."""
