"""Terzaghi's column against its series solution: the errors of a consolidation run."""
import numpy as np


def errors(column, results):
    """{t: (max |p - exact| / p0, |settlement - exact| / exact)} of :func:`run_column`'s results."""
    return {t: (float(np.max(np.abs(p - column.pressure(d, t))) / column.p0),
                float(abs(s - column.settlement(t)) / column.settlement(t)))
            for t, (d, p, s) in results.items()}
