"""What the CLI's commands do, one module each: ``sdec check / pack / plot`` (``jobs``),
``sdec run`` (``runner``), ``sdec batch`` (``batch``), the Dask scheduler probe
(``scheduler``) and where the tasks of ``batch`` and ``calibrate`` run (``executors``).
``sdec calibrate`` is the package :mod:`sdec_cli.calibrate`."""
