"""Every learning law as small pure functions (no state, no environment): ``classic``
(P-, PD-, adaptive-type, projection, the zero-phase Q-filter), ``hierarchical`` (the
QDrone/gimbal sliding-surface ILC), ``flexible`` (the flexible-arm equations) and
``deadzone`` (the dead-zone inverses the controllers use)."""
