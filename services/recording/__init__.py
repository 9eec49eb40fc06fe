"""Recording and export: MCAP files, their replay and summaries, Minari datasets, Foxglove scenes (files and live),
TensorBoard scalars."""
