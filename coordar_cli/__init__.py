"""The application layer: the ``coordar`` and ``graspkit`` command lines.

The commands wire the three library packages together: ``coordar`` (the estimator, which never
imports a simulator), ``sim_scenes`` (PyBullet scenes and datasets) and ``graspkit`` (the robot).
Only this layer may import all three.

- :mod:`coordar_cli.main`: ``coordar`` (generate, export-bop, train, bench, estimate, demo,
  track, contact-sheet), one module per subcommand in :mod:`coordar_cli.commands`;
- :mod:`coordar_cli.graspkit_main`: ``graspkit`` (trials, sensitivity).
"""
