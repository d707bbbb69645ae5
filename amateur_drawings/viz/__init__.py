"""What the toolkit shows: box / mask / skeleton overlays and galleries (``overlays``), small OpenCV plots
(``plots``) and the one rule for HTML pages: escaping and the content security policy (``webpage``). No torch."""
