"""The numba kernels: everything that runs inside the time step or the packing's growth.

Pure functions over arrays, no I/O and no deck (docs/architecture.md, "Modules"): the paper's
law (``laws``), the tail law (``law_tail``), the pair passes (``forces``), free rotations
(``rotations``), the step (``integrate``), the race-free partition (``partition``), the
team's barrier (``team``), the pair search and growth (``neighbours``, ``grow``) and the
CPU-independent array arithmetic (``portable_kernels``)."""
