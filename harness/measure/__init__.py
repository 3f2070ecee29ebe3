"""What turns a run or a track file into numbers with intervals: the phase analysis, the top layer's series and fit, coarse-graining, the ensemble term."""
