"""Files and the terminal: atomic writers and readers (``writers``), checksums
(``integrity``), output folders, markers, manifests and locks (``folders``), the run log and
signals (``runlog``), crack files (``cracks``) and ``sdec plot`` (``plot``)."""
