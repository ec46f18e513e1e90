"""What a run leaves in its output directory: summary.json, log.csv and figures/."""
