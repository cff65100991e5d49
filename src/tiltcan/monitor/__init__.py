"""``tiltcan monitor``: a read-only live view of the bus (stats: model, view: rich, loop: the bus)."""
