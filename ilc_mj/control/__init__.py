"""The control layer: every learning law as pure functions (``laws``), the dm_control
policies that hold a law's memory (``policies``), the registry that task files name laws by
(``registry``) and lifted models from MuJoCo's linearisation (``lifted``)."""
