"""Studies of many runs: campaigns, falsification, margins and side-by-side comparisons."""
