"""An example ILC law packaged outside ilc_mj: P-type learning with a Q-filter over PD
feedback (:class:`~ilc_mj_example_law.law.PQPolicy`), registered as the ``ilc_mj.laws``
entry point ``pq`` in this package's pyproject.toml."""

from ilc_mj_example_law.law import PQGains, PQPolicy, pq_update

__all__ = ["PQGains", "PQPolicy", "pq_update"]
