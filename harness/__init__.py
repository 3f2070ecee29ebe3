"""drumrheo.harness: DEM decks and runs (LIGGGHTS), tracks, video tracking, phase-lag analysis."""
