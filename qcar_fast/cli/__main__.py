"""``python -m qcar_fast.cli``: the console script (``_entry.run``: signals first, then the commands)."""

from qcar_fast._entry import run

run()
