"""The programme registry: one entry per loading programme, nothing else to edit to add one.

Each :class:`Entry` names the class that runs the programme (``"module:Class"`` inside
``sdec_cli.programmes``, imported only when a run needs it), the ``[loading]`` keys it reads
(the ``sdec new`` templates and docs/deck.md show only those), the values its template sets,
and whether it is quasistatic (default damping 0.4, mass scaling allowed) or dynamic (default
damping 0).  Pure data: imported by :mod:`sdec_cli.deck`, so it imports nothing.

To add a programme: write ``sdec_cli/programmes/<module>.py`` with a class that has the
methods listed in :mod:`sdec_cli.programmes`, then add one ``Entry`` below.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# [loading] keys shared by the quasistatic platen programmes
_PLATEN = ("strain_rate", "ramp_time", "hold_time", "stop_strain", "stop_post_peak", "damping")
_CONTROL = ("control", "gauge_length", "control_rate", "control_every", "control_time")


@dataclass(frozen=True)
class Entry:
    name: str
    target: str                 # "module:Class" in sdec_cli.programmes
    doc: str
    keys: tuple[str, ...]       # [loading] keys the programme reads
    quasistatic: bool = True
    template: dict = field(default_factory=dict)  # section -> key -> value for `sdec new`
    controls: tuple[str, ...] = ("platen",)  # the loading.control values it runs


ENTRIES = (
    Entry("compression", "uniaxial:Uniaxial", "quasistatic uniaxial compression between "
          "glued platens; unloading-reloading cycles with loading.cycle_strain",
          _PLATEN + _CONTROL + ("cycle_strain", "cycle_unload_to"),
          controls=("platen", "lateral")),
    Entry("tension", "uniaxial:Uniaxial", "quasistatic uniaxial tension between glued platens",
          _PLATEN + _CONTROL,
          template={"loading": {"stop_strain": 0.002, "stop_post_peak": 0.2}},
          controls=("platen", "gauge")),
    Entry("triaxial", "triaxial:Triaxial", "triaxial compression: a hydrostatic phase to the "
          "confining pressure (forces on the lateral surface elements), then axial loading at "
          "constant confinement", _PLATEN + ("control_every", "control_time",
                                             "confining_pressure", "hydrostatic_time"),
          template={"loading": {"confining_pressure": 5e6, "stop_strain": 0.01,
                                "stop_post_peak": 0.5}}),
    Entry("hopkinson", "hopkinson:Hopkinson", "split Hopkinson pressure bar: prescribed face "
          "velocities or elastic bars",
          ("strain_rate", "damping", "duration", "velocity_file", "pulse_rise_time",
           "pulse_duration", "bars", "bar_young_modulus", "bar_density", "bar_diameter",
           "incident_strain_file"), quasistatic=False,
          template={"specimen": {"diameter": 0.036, "height": 0.036, "radius_min": 0.45e-3,
                                 "radius_max": 2.35e-3, "size_law": "fuller",
                                 "elements": 6200, "compacity": 0.64},
                    "loading": {"strain_rate": 350.0},
                    "output": {"snapshot_every": 1000, "history_every": 5}}),
    Entry("brazilian", "brazilian:Brazilian", "Brazilian splitting test: a disc (the "
          "cylinder on its side, height = thickness) pressed along a diameter between flat "
          "platens", ("strain_rate", "ramp_time", "stop_strain", "stop_post_peak", "damping"),
          template={"specimen": {"diameter": 0.032, "height": 0.016, "elements": 2000},
                    "loading": {"stop_strain": 0.004, "stop_post_peak": 0.3}}),
    Entry("bending", "bending:Bending", "three-point bending of a notched beam (the box: "
          "length along x, width along y, depth along z) on two supports under a loading "
          "nose, frictional contacts only; deflection or crack-mouth opening (CMOD) control",
          ("strain_rate", "ramp_time", "stop_strain", "stop_post_peak", "damping", "control",
           "control_rate", "control_every", "control_time", "span", "notch_to_depth",
           "notch_width"),
          template={"specimen": {"shape": "box", "diameter": None, "width": 0.09,
                                 "depth": 0.01, "height": 0.02, "elements": 0},
                    "material": {"platen_links": "none"},
                    "loading": {"control": "cmod", "stop_strain": 0.02,
                                "stop_post_peak": 0.05, "notch_to_depth": 0.5}},
          controls=("platen", "cmod")),
)

REGISTRY = {e.name: e for e in ENTRIES}
NAMES = tuple(REGISTRY)
