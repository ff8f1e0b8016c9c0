"""REBOUND's IAS15 as the reference for treesph's N-body runs (an independent code on the same bodies).

`compare(scene, ...)` runs a scene with treesph and the same particles, in
Cartesian form, with REBOUND IAS15 (direct gravity, no softening), and at
`samples` synchronisation times records each code's relative energy error and
the largest position difference in units of the system's size (the outer
semi-major axis of a triple, the virial radius of a Plummer sphere).  Used by
the tests (tests/test_nbody.py) and analysis/nbody_rebound.py.
"""
import time

import numpy as np


def compare(scene_path, sets=(), samples=64, end=None, *, outdir):
    """Energy errors and position differences of treesph against REBOUND at `samples` times."""
    import rebound

    from treesph.simulation import Simulation

    probe = Simulation.from_scene(scene_path, sets=list(sets), quiet=True, run={"output_dir": outdir})
    end = end or probe.scene["run"]["end_time"]
    interval = end / samples
    sim = Simulation.from_scene(scene_path, sets=list(sets), quiet=True,
                                run={"output_dir": outdir, "end_time": end, "output_interval": interval})
    p = sim.particles
    order = np.argsort(p.ids)
    reb = rebound.Simulation()
    reb.G = sim.scene["gravity"]["G"]
    reb.integrator = "ias15"
    for k in order:
        reb.add(m=p.mass[k], x=p.pos[k, 0], y=p.pos[k, 1], z=p.pos[k, 2],
                vx=p.vel[k, 0], vy=p.vel[k, 1], vz=p.vel[k, 2])
    e0_reb = reb.energy()
    ic = sim.scene["initial_conditions"]
    size = ic["outer_a"] if ic["model"] == "triple" else 1.0
    rows = []
    wall_treesph = wall_reb = 0.0
    for k in range(1, samples + 1):
        t = k * interval
        t0 = time.perf_counter()
        sim.run(until=t)
        wall_treesph += time.perf_counter() - t0
        t0 = time.perf_counter()
        reb.integrate(t, exact_finish_time=1)
        wall_reb += time.perf_counter() - t0
        q = sim.particles
        mine = q.pos[np.argsort(q.ids)]
        theirs = np.array([[s.x, s.y, s.z] for s in reb.particles])
        rows.append({"t": t, "energy_treesph": sim.conservation()[0], "energy_rebound": (reb.energy() - e0_reb) / abs(e0_reb),
                     "position_difference": float(np.abs(mine - theirs).max() / size)})
    diff = np.array([r["position_difference"] for r in rows])
    bad = np.flatnonzero(diff > 1e-6)
    agree = rows[bad[0] - 1]["t"] if bad.size and bad[0] > 0 else (0.0 if bad.size else rows[-1]["t"])
    return {"scene": str(scene_path), "sets": list(sets), "gravity": sim.scene["gravity"], "steps": sim.step_number,
            "wall_treesph_s": wall_treesph, "wall_rebound_s": wall_reb, "agree_1e-6_until": agree, "rows": rows,
            "info": {k: float(v) if isinstance(v, (float, np.floating)) else v for k, v in sim.info.items()}}
