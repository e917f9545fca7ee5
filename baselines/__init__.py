"""Reference models: the LaneAF baseline (:mod:`lanebench.baselines.laneaf`). Importing it imports torch."""
