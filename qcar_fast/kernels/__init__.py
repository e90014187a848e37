"""Compute kernels, numba only: ``block.py`` (the working block every sweep kernel shares),
``cpu.py`` (RK4: sweeps and time histories), ``located.py`` (its switch location),
``matrix.py`` (the step-matrix kernels), ``frequency.py`` (the frequency domain)."""
