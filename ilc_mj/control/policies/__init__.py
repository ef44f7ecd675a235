"""ILC policies: ``policy(time_step) -> action`` objects that record their trial and learn
between trials by calling the pure laws of :mod:`ilc_mj.control.laws`."""
