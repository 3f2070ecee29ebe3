"""Roll-ups over many runs, each a drumrheo command: the drum campaign, the slab length, the levers, the layer verdict, the axial modes, the antithetic pair."""
