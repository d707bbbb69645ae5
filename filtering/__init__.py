"""Dataset curation: embeddings, cluster review, near-duplicates, manual review (uses :mod:`amateur_drawings`)."""
