"""Where the step kernel's time goes: links, contacts and integration, sampled at the end of a
run for the performance line (docs/architecture.md, "Performance line").

The step kernel is one fused call, so its phases cannot be timed inside it.  Instead
:func:`sample` runs the same compiled kernel (:func:`sdec_cli.kernels.integrate.advance`, no new
compilation) a few steps three times on copies of the final state: with no pair at all
(integration: kick, drift, damping, boundaries), with the links only and with the contacts
only.  The differences give the link and contact times; the three are then shares of the
kernel time.  The run's state is never touched.  Imports numpy and the kernel modules only.
"""

from __future__ import annotations

import time

import numpy as np
from numba import get_num_threads

from sdec_cli.kernels import integrate

# the sample costs about this share of the stepping time (three passes of `steps` steps)
SAMPLE_SHARE = 0.003
MIN_STEPS, MAX_STEPS = 3, 200


def _copies(sim, links: bool, contacts: bool):
    b, lk, c, g = sim.kernel_args()
    b = b._replace(pos=b.pos.copy(), vel=b.vel.copy(), force=b.force.copy(),
                   damp_work=b.damp_work.copy(), ext_work=b.ext_work.copy(),
                   ref_pos=b.ref_pos.copy(), leaf_force=b.leaf_force.copy(),
                   angvel=b.angvel.copy(), torque=b.torque.copy(),
                   leaf_torque=b.leaf_torque.copy(), spin_damp_work=b.spin_damp_work.copy())
    lk = lk._make(x.copy() for x in lk) if links else lk._make(x[:0] for x in lk)
    c = c._make(x.copy() for x in c) if contacts else c._make(x[:0] for x in c)
    if not links:
        g = g._replace(links=np.zeros_like(g.links), link_ptr=np.zeros_like(g.link_ptr),
                       link_elem=g.link_elem[:0], link_pair=g.link_pair[:0])
    if not contacts:
        g = g._replace(contacts=np.zeros_like(g.contacts),
                       contact_ptr=np.zeros_like(g.contact_ptr),
                       contact_elem=g.contact_elem[:0], contact_pair=g.contact_pair[:0])
    return b, lk, c, g


def seconds_alone(sim, steps: int, links: bool, contacts: bool, clock=None) -> float:
    """Seconds of ``clock`` (wall, ``time.perf_counter``, by default) of ``steps`` steps of the
    step kernel on copies of the state, with the links and the contacts only if asked (no pair
    at all: the integration alone)."""
    clock = clock or time.perf_counter
    b, lk, c, g = _copies(sim, links, contacts)
    law = sim.law._replace(trigger=1e300)  # never ask for a contact rebuild
    bc = sim.bc._replace(force=sim.bc.force.copy(), speed=sim.bc.speed.copy())
    t0 = clock()
    integrate.advance(steps, sim.dt, sim.state.clock.step, b, lk, c, g, law, bc,
                      sim.acc.copy(), get_num_threads())
    return clock() - t0


def sample(sim, stepping_seconds: float) -> dict:
    """Shares (summing to 1) of links, contacts and integration in the kernel's time, and the
    number of steps each pass made; {} when the run made too few steps to tell."""
    if sim.step < 10 or stepping_seconds <= 0:
        return {}
    per_step = stepping_seconds / sim.step
    steps = int(min(MAX_STEPS, max(MIN_STEPS, SAMPLE_SHARE * stepping_seconds / per_step)))
    t_int = seconds_alone(sim, steps, False, False)
    t_links = max(0.0, seconds_alone(sim, steps, True, False) - t_int)
    t_contacts = max(0.0, seconds_alone(sim, steps, False, True) - t_int)
    total = t_int + t_links + t_contacts
    if total <= 0:
        return {}
    return {"links": t_links / total, "contacts": t_contacts / total,
            "integration": t_int / total, "steps": steps}
