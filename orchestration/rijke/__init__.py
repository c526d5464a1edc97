"""The Rijke layer: what this project's plant and controller mean to a run, on top of
the generic core (cosim/) and the configuration (config/).

- ``roles``: the plant and controller roles: which columns are the modal state (the
  divergence guard's and the figures'), the plant variant a run used;
- ``summary``: the figures of merit of a run (settling, peak command, final gains),
  the one-line report and a study's metrics;
- ``monolithic``: the same library code in one loop without FMI, on the core's loop;
- ``plots``: the paper's figures, the comparison, a study's maps and histograms.
"""
