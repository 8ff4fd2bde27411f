"""The specimen's packing, one concern a module (imports go down this list, never up):

- :mod:`~sdec_cli.specimen.geometry` - the container (shape, volume, section), the checks of
  the specimen's parameters, the size laws, and :class:`~sdec_cli.specimen.geometry.Packing`;
- :mod:`~sdec_cli.specimen.lattice` - the FCC lattice the growth starts from, the platens'
  layers (and the Brazilian test's strips);
- :mod:`~sdec_cli.specimen.quality` - the quality report and the overlaps measured on reading;
- :mod:`~sdec_cli.specimen.growth` - :func:`~sdec_cli.specimen.growth.build_packing`: radii,
  lattice, the growth schedule over the kernels of ``grow.py`` and ``neighbours.py``, platens;
- :mod:`~sdec_cli.specimen.files` - ``packing.h5`` with its checksum, the VTU view, the radius
  histogram (CSV).

Plain Python over numpy; none of them imports click or the deck module (``spec`` is any object
with the specimen section's attributes, docs/packing.md).  Import the names from their module:
this package's ``__init__`` loads none of them.
"""
