"""What every component of the step loop reads: the particles, the geometry, the clock."""
import numpy as np


class State:
    """The run's particles (`particles`, replaced in place when a tree build or accretion
    changes them), the communicator, the geometry (dimension, periods with inf on open axes,
    `box3`: period per axis padded to three, 0 where open), the clock (the block stepper:
    ticks, the time variable, the scale factor) and the step counter.  `initialised` turns
    true once the forces of t = 0 exist (the relative gravity tolerance then refers to them)."""

    def __init__(self, particles, comm, dim, periods, clock, step_number=0):
        self.particles = particles
        self.comm = comm
        self.dim = dim
        self.periods = periods
        self.box3 = np.zeros(3)
        self.box3[:dim] = np.where(np.isfinite(periods), periods, 0.0)
        self.clock = clock
        self.step_number = int(step_number)
        self.initialised = False

    @property
    def scale_factor(self):
        return self.clock.scale_factor

    @property
    def hubble(self):
        return self.clock.hubble
