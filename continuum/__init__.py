"""drumrheo.continuum: the GDR-MiDi mu(I) model of an oscillated inclined layer.

Never imports the engine side (``harness``).
"""
