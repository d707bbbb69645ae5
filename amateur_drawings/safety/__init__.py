"""What untrusted input may ask of the toolkit: the size, count and product limits checked before allocating
(:mod:`amateur_drawings.safety.limits`) and how file names are written into logs and reports
(:mod:`amateur_drawings.safety.names`). The rules themselves are listed in the safety documentation."""
