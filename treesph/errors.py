"""Errors a run can stop with."""


class RunError(RuntimeError):
    """A run that cannot go on (non-finite values, collapsing time steps, an h iteration
    that does not converge); the last snapshot written stays on disk."""
