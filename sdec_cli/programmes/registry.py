"""The programme registry: one entry per loading programme, nothing else to edit to add one.

Each :class:`Entry` names the class that runs the programme (``"module:Class"`` inside
``sdec_cli.programmes``, a subclass of :class:`~sdec_cli.programmes.base.Programme` that
declares its ``[loading]`` keys and its checks), a one-line description and the values its
``sdec new`` template sets.  Pure data: it imports nothing.

To add a programme: write ``sdec_cli/programmes/<module>.py`` with its class (the contract:
:mod:`sdec_cli.programmes.base`), then add one ``Entry`` below.  ``VARIANTS`` are templates
of a programme with a few values changed (``sdec new cyclic``).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Entry:
    name: str
    target: str                 # "module:Class" in sdec_cli.programmes
    doc: str
    template: dict = field(default_factory=dict)  # section -> key -> value for `sdec new`


ENTRIES = (
    Entry("compression", "uniaxial:Compression", "quasistatic uniaxial compression between "
          "glued platens; unloading-reloading cycles with loading.cycle_strain"),
    Entry("tension", "uniaxial:Tension", "quasistatic uniaxial tension between glued platens",
          template={"loading": {"stop_strain": 0.002, "stop_post_peak": 0.2}}),
    Entry("triaxial", "triaxial:Triaxial", "triaxial compression: a hydrostatic phase to the "
          "confining pressure (forces on the lateral surface elements), then axial loading at "
          "constant confinement",
          template={"loading": {"confining_pressure": 5e6, "stop_strain": 0.01,
                                "stop_post_peak": 0.5}}),
    Entry("hopkinson", "hopkinson:Hopkinson", "split Hopkinson pressure bar: prescribed face "
          "velocities or elastic bars",
          template={"specimen": {"diameter": 0.036, "height": 0.036, "radius_min": 0.45e-3,
                                 "radius_max": 2.35e-3, "size_law": "fuller",
                                 "elements": 6200, "compacity": 0.64},
                    "loading": {"strain_rate": 350.0},
                    "output": {"snapshot_every": 1000, "history_every": 5}}),
    Entry("brazilian", "brazilian:Brazilian", "Brazilian splitting test: a disc (the "
          "cylinder on its side, height = thickness) pressed along a diameter between flat "
          "platens",
          template={"specimen": {"diameter": 0.032, "height": 0.016, "elements": 2000},
                    "loading": {"stop_strain": 0.004, "stop_post_peak": 0.3}}),
    Entry("bending", "bending:Bending", "three-point bending of a notched beam (the box: "
          "length along x, width along y, depth along z) on two supports under a loading "
          "nose, frictional contacts only; deflection or crack-mouth opening (CMOD) control",
          template={"specimen": {"shape": "box", "diameter": None, "width": 0.09,
                                 "depth": 0.01, "height": 0.02, "elements": 0},
                    "material": {"platen_links": "none"},
                    "loading": {"control": "cmod", "stop_strain": 0.02,
                                "stop_post_peak": 0.05, "notch_to_depth": 0.5}}),
    Entry("spalling", "spalling:Spalling", "spalling test: a compressive pulse from an elastic "
          "input bar reflects as tension at the free rear face of a long cylinder",
          template={"specimen": {"diameter": 0.010, "height": 0.050, "radius_min": 0.3e-3,
                                 "radius_max": 0.7e-3, "elements": 3900, "compacity": 0.6},
                    "loading": {"pulse_stress": 40e6, "pulse_rise_time": 2e-6,
                                "pulse_duration": 9.9e-6, "duration": 50e-6,
                                "bar_diameter": 0.010},
                    "output": {"snapshot_every": 500, "history_every": 2}}),
)

REGISTRY = {e.name: e for e in ENTRIES}
NAMES = tuple(REGISTRY)

# `sdec new NAME`: a variant of a programme's template: name -> (programme, title,
# {key: value text})
VARIANTS = {
    "cyclic": ("compression", "cyclic compression, unloading-reloading cycles",
               {"cycle_strain": "0.0005", "cycle_unload_to": "0.1", "stop_strain": "0.005",
                "stop_post_peak": "0.2"}),
}

# the programmes sdec calibrate composes (the energy criterion's tension and compression runs)
COMPRESSION, TENSION = "compression", "tension"
