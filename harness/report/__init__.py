"""One run (or a pair of engines) -> figures, JSON and Markdown: compare, the layer against the continuum, the drum's flow and profiles, the cross-check, the demo."""
