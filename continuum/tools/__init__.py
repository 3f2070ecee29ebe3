"""Infrastructure, not physics: errors and range checks (``errors``), atomic files, JSON and PNG
(``io``), cluster helpers (``cluster``), the one figure style (``figures``). Used by ``continuum``
and ``harness`` alike; imports nothing of either."""
