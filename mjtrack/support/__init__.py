"""What every room stands on: the JIT switch, scratch memory, small linear algebra and geometry,
the one input check, log.csv's columns, and the process plumbing (GL, MuJoCo's log, signals, children)."""
